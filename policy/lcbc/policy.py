"""``LCBCPolicy``: the learned baseline behind the one Policy interface.

    policy = LCBCPolicy.load("policy/weights/lcbc.pt", live_scene="D")
    policy.reset(task, obs, instruction); action, mode = policy.act(obs)   # mode: "relative"

Each step it embeds nothing new (the instruction is embedded once per subtask), resizes both views,
and predicts a chunk of relative actions. ``execution="ensemble"`` (default) acts on ACT's
temporal ensemble: the average of every chunk predicted so far for this step, weighted
``exp(-m * age)`` with older predictions first (m = 0.01, ACT's); ``"chunk"`` plays each chunk
through before asking again; ``"step"`` uses only each prediction's first action.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from policy.base import Policy

EXECUTIONS = ("ensemble", "chunk", "step")
ENSEMBLE_M = 0.01
DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "lcbc.pt"


def load_weights(path: str | Path) -> dict[str, Any]:
    """A weights file written by policy.tools.train_lcbc; a clear error for anything else."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no LCBC weights at {path}; train them with python -m policy.tools.train_lcbc "
                         f"(shipped: {DEFAULT_WEIGHTS})")
    try:
        w = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # noqa: BLE001 - re-raised with the file named
        raise ValueError(f"{path} is not a readable LCBC weights file: {type(e).__name__}: {e}") from e
    from policy.lcbc.config import FORMAT

    if not isinstance(w, dict) or w.get("format") != FORMAT:
        raise ValueError(f"{path} is not an LCBC weights file of format {FORMAT}")
    return w


def weights_identity(path: str | Path) -> dict[str, Any]:
    """What a run folder records of the weights: their file's sha1, config and training scenes."""
    from sim.cache import file_digest

    w = load_weights(path)
    return {"sha1": file_digest(path), "config": w["config"], "scenes": list(w["scenes"])}


class LCBCPolicy(Policy):
    def __init__(self, weights: dict[str, Any], *, live_scene: str = "D", allow_live: bool = False,
                 execution: str = "ensemble", encoder=None) -> None:
        import torch

        from policy.lcbc.config import LCBCConfig
        from policy.lcbc.model import LCBCNet

        if execution not in EXECUTIONS:
            raise ValueError(f"unknown execution {execution!r}; choose one of: {', '.join(EXECUTIONS)}")
        if live_scene in weights["scenes"] and not allow_live:
            raise ValueError(f"these LCBC weights were trained on scene {live_scene} (scenes "
                             f"{', '.join(weights['scenes'])}): running there is not zero-shot")
        self.cfg = LCBCConfig.from_dict(weights["config"])
        self.net = LCBCNet(self.cfg)
        self.net.load_state_dict(weights["model"])
        self.net.eval()
        self.mean = np.asarray(weights["obs_mean"], np.float32)
        self.std = np.asarray(weights["obs_std"], np.float32)
        self.execution = execution
        self._encoder = encoder
        self._emb: dict[str, np.ndarray] = {}
        self._torch = torch
        self.trace = []
        self.gave_up = None

    @classmethod
    def load(cls, path: str | Path = DEFAULT_WEIGHTS, **kw) -> "LCBCPolicy":
        return cls(load_weights(path), **kw)

    def embed(self, instruction: str) -> np.ndarray:
        if instruction not in self._emb:
            if self._encoder is None:
                from policy.lcbc.lang_table import load_encoder

                self._encoder = load_encoder()
            self._emb[instruction] = self._encoder.encode([instruction])[0]
        return self._emb[instruction]

    def reset(self, task: str, obs: dict[str, np.ndarray], instruction: str = "") -> None:
        self.task, self.lang = task, self.embed(instruction or task.replace("_", " "))
        self.t = 0
        self.chunks: list[tuple[int, np.ndarray]] = []  # (step it was predicted at, (chunk, 7))
        self.trace = []
        self.gave_up = None

    def predict(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The network's chunk of actions for ``obs``: (chunk, 7), gripper as +-1."""
        from policy.lcbc.features import views

        torch = self._torch
        s, g = views(obs, self.cfg.static_size, self.cfg.gripper_size)
        to = lambda x: torch.from_numpy(np.ascontiguousarray(x)).permute(2, 0, 1)[None].float() / 255.0  # noqa: E731
        o = torch.from_numpy((np.asarray(obs["robot_obs"], np.float32) - self.mean) / self.std)[None]
        with torch.no_grad():
            cont, grip = self.net(to(s), to(g), o, torch.from_numpy(self.lang)[None].float())
        return np.concatenate([cont[0].numpy(), np.where(grip[0].numpy() > 0, 1.0, -1.0)[:, None]], axis=1)

    def act(self, obs: dict[str, np.ndarray]) -> tuple[np.ndarray, str]:
        k = self.cfg.chunk
        if self.execution == "chunk":
            if not self.chunks or self.t - self.chunks[-1][0] >= k:
                self.chunks = [(self.t, self.predict(obs))]
            t0, c = self.chunks[-1]
            action = c[self.t - t0]
        else:
            self.chunks.append((self.t, self.predict(obs)))
            if self.execution == "step":
                self.chunks = self.chunks[-1:]
            self.chunks = [(t0, c) for t0, c in self.chunks if self.t - t0 < k]
            preds = np.stack([c[self.t - t0] for t0, c in self.chunks])  # oldest first
            w = np.exp(-ENSEMBLE_M * np.arange(len(preds)))
            action = (w[:, None] * preds).sum(0) / w.sum()
            action[6] = 1.0 if action[6] >= 0 else -1.0
        self.trace.append({"step": self.t, "mode": "relative", "queries": len(self.chunks),
                           "action": [round(float(x), 4) for x in action]})
        self.t += 1
        return np.asarray(action, dtype=np.float64), "relative"
