"""The settings of one policy.eval run, typed and frozen, and how a run folder's config.json is read.

A run folder holds ``config.json``: ``RunConfig.as_json()``. A rerun into the same folder resumes
only when its config equals the folder's; ``differences`` names the fields that differ. Fields
added since older folders were written take the behaviour those runs had (``scene`` D, the
default searched scenes, test phrasings), and so do search options added since (their defaults
are the old behaviour), so older folders still resume.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from typing import Any


def _plain(x: Any) -> Any:
    """JSON's view of a value (tuples become lists), for comparing with what a file holds."""
    return json.loads(json.dumps(x, default=str))


@dataclass(frozen=True)
class RunConfig:
    segmenter: str
    segmenter_identity: dict
    protocol: str
    episodes_arg: int
    max_steps: int
    search: str
    search_config: dict
    seed: int
    routing: str
    data: str
    tasks: tuple[str, ...] | None = None
    scene: str = "D"
    search_scenes: tuple[str, ...] | None = None
    search_live_scene: bool = False
    instructions: str = "test"
    shift: dict | None = None  # sim.shift_spec.Shift.identity() of the live cameras' shift; None: clean
    policy: str = "search"  # policy.factory.POLICIES
    policy_identity: dict | None = None  # lcbc: policy.lcbc.policy.weights_identity and the execution
    env: str = "calvin-like"  # policy.factory.ENVS

    def __post_init__(self) -> None:
        for name in ("tasks", "search_scenes"):
            v = getattr(self, name)
            if v is not None and not isinstance(v, tuple):
                object.__setattr__(self, name, tuple(v))

    def as_json(self) -> dict[str, Any]:
        d = asdict(self)
        for name in ("tasks", "search_scenes"):
            if d[name] is not None:
                d[name] = list(d[name])
        return _plain(d)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "RunConfig":
        from policy.config import SearchConfig

        names = {f.name for f in fields(cls)}
        known = {k: v for k, v in d.items() if k in names}
        if isinstance(known.get("search_config"), dict) and known["search_config"]:  # options added since: their defaults are the old behaviour
            known["search_config"] = {**SearchConfig().as_dict(), **known["search_config"]}
        required = {"segmenter", "segmenter_identity", "protocol", "episodes_arg", "max_steps", "search",
                    "search_config", "seed", "routing", "data"}
        absent = sorted(required - set(known))
        if absent:
            raise ValueError(f"not a policy.eval config (missing {', '.join(absent)})")
        return cls(**known)  # keys this version does not know are not settings of the run

    def differences(self, other: "RunConfig") -> list[str]:
        """The fields whose values differ (as JSON sees them), sorted; [] for the same run."""
        a, b = self.as_json(), other.as_json()
        return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
