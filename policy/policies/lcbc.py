"""The learned baseline (language-conditioned behaviour cloning) as a registered kind: its weights file."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from policy.policies.base import PolicyKind, PolicySetup, Prepared


@dataclass(frozen=True)
class LCBCSetup(PolicySetup):
    kind = "lcbc"
    own_splits = ()

    weights: str = ""
    execution: str = "ensemble"
    identity: dict = field(default_factory=dict)  # weights_identity and the execution

    def record(self) -> dict[str, Any]:
        return {"segmenter": "none", "segmenter_identity": {}, "search": "none", "search_config": {},
                "policy_identity": dict(self.identity)}

    def label(self) -> str:
        return f"lcbc ({self.execution})"

    def folder_parts(self) -> tuple[str, str]:
        return "lcbc", self.execution

    def check_live_scene(self, scene: str, allow_live: bool) -> None:
        if scene in self.identity["scenes"] and not allow_live:
            raise ValueError(f"--weights {self.weights} were trained on scene {scene} (scenes "
                             f"{', '.join(self.identity['scenes'])}): running there is not zero-shot (pass "
                             "--search-live-scene for an ablation)")

    def check_search_scenes(self, search_scenes) -> None:
        if search_scenes:
            raise ValueError("--search-scenes applies to the search policy; the learned one's scenes are those its "
                             "weights were trained on")

    def prepare(self, cfg, data, *, scene: str, tasks, search_scenes, todo: bool) -> Prepared:
        scenes = tuple(self.identity["scenes"])
        return Prepared(scenes, f"policy lcbc, weights {self.weights} (trained on scenes {', '.join(scenes)})")

    def make(self, prepared: Prepared, *, scene: str, search_scenes, search_live: bool):
        from policy.lcbc.policy import LCBCPolicy

        return LCBCPolicy.load(self.weights, live_scene=scene, allow_live=search_live, execution=self.execution)


class LCBCKind(PolicyKind):
    name = "lcbc"
    learned = True
    options = {"weights": "a weights file of policy.tools.train_lcbc (default: the shipped policy/weights/lcbc.pt)",
               "execution": "how its action chunks are played: ensemble (default), chunk or step"}

    def build(self, *, scene: str, search_live: bool = False, weights=None, execution: str = "ensemble"):
        """``weights``: a file of policy.tools.train_lcbc (default the shipped ones); ``execution``: one of
        policy.lcbc.policy.EXECUTIONS."""
        from policy.lcbc.policy import DEFAULT_WEIGHTS, LCBCPolicy

        return LCBCPolicy.load(weights or DEFAULT_WEIGHTS, live_scene=scene, allow_live=search_live,
                               execution=execution)

    def parse(self, cfg) -> LCBCSetup:
        from pathlib import Path

        from policy.lcbc.policy import DEFAULT_WEIGHTS, EXECUTIONS, weights_identity

        if cfg.execution not in EXECUTIONS:
            raise ValueError(f"--execution {cfg.execution!r}: choose one of {', '.join(EXECUTIONS)}")
        weights = str(Path(cfg.weights or DEFAULT_WEIGHTS))
        try:
            identity = {**weights_identity(weights), "execution": cfg.execution}
        except (ValueError, OSError) as e:
            raise ValueError(f"--weights: {e}") from e
        return LCBCSetup(weights=weights, execution=cfg.execution, identity=identity)
