"""The training data of the learned baseline: the annotated windows of a data set's training split
(in chosen scenes), their frames resized once and cached, and batches of (views, robot_obs,
instruction embedding, chunk of relative actions) drawn from them.

    data = load_bc_data("data/calvin_like", scenes=("A", "B", "C"), static_size=64, gripper_size=64)
    batch = data.batch(rng, 64, chunk=10, lang=table)  # table: lang.PhraseTable

The cache (``<cache>/lcbc/<key>.npz``, keyed by the split's content and the sizes) holds every
frame of the split, so that each scene subset (a validation fold) reads the same file.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CACHE_VERSION = 1


@dataclass
class BCData:
    """Frames of a split (row = global frame id) and the windows training draws from."""

    static: np.ndarray      # (N, S, S, 3) uint8
    gripper: np.ndarray     # (N, G, G, 3) uint8
    robot_obs: np.ndarray   # (N, 15) float32
    rel_actions: np.ndarray  # (N, 7) float32
    windows: list           # sim.dataset.AnnotatedWindow, those training draws from

    def __post_init__(self) -> None:
        if not self.windows:
            raise ValueError("no annotated windows to train on (check the scenes and the data set)")
        lengths = np.array([len(w) for w in self.windows])
        self._starts = np.array([w.start for w in self.windows])
        self._ends = np.array([w.end for w in self.windows])
        self._cum = np.concatenate([[0], np.cumsum(lengths)])

    @property
    def samples(self) -> int:
        return int(self._cum[-1])

    def obs_stats(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean and std (floored) of robot_obs over the windows' frames: the network's normaliser."""
        rows = np.concatenate([np.arange(w.start, w.end + 1) for w in self.windows])
        x = self.robot_obs[rows]
        return x.mean(0).astype(np.float32), np.maximum(x.std(0), 1e-3).astype(np.float32)

    def batch(self, rng: np.random.Generator, size: int, chunk: int, lang_of) -> dict[str, np.ndarray]:
        """``size`` samples drawn uniformly over the windows' frames: views, robot_obs, the embedding
        ``lang_of(window, rng)`` and the next ``chunk`` relative actions of the window, with a mask of
        those inside it (the last action is repeated past the window's end, masked out)."""
        k = rng.integers(0, self.samples, size)
        w = np.searchsorted(self._cum, k, side="right") - 1
        t = self._starts[w] + (k - self._cum[w])
        offs = t[:, None] + np.arange(chunk)[None, :]
        mask = offs <= self._ends[w][:, None]
        offs = np.minimum(offs, self._ends[w][:, None])
        return {"static": self.static[t], "gripper": self.gripper[t], "robot_obs": self.robot_obs[t],
                "lang": np.stack([lang_of(self.windows[i], rng) for i in w]).astype(np.float32),
                "actions": self.rel_actions[offs], "mask": mask}


def cache_key(split_dir: Path, static_size: int, gripper_size: int) -> str:
    from policy.index import split_identity

    blob = json.dumps({"v": CACHE_VERSION, "split": split_identity(split_dir), "static": static_size,
                       "gripper": gripper_size}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def build_cache(split_dir: Path, static_size: int, gripper_size: int, path: Path, progress: bool = True) -> None:
    """Every frame of the split resized to the network's sizes, written atomically to ``path``."""
    from tqdm import tqdm

    from policy.lcbc.features import resize_view
    from sim.cache import atomic_path
    from sim.dataset import CalvinSplit

    split = CalvinSplit(split_dir)
    n = int(split.ep_start_end_ids.max()) + 1 if len(split.ep_start_end_ids) else 0
    static = np.zeros((n, static_size, static_size, 3), np.uint8)
    gripper = np.zeros((n, gripper_size, gripper_size, 3), np.uint8)
    robot_obs = np.zeros((n, 15), np.float32)
    rel = np.zeros((n, 7), np.float32)
    present = np.zeros(n, bool)
    keys = ("rgb_static", "rgb_gripper", "robot_obs", "rel_actions")
    frames = [i for s, e in split.ep_start_end_ids for i in range(int(s), int(e) + 1)]
    for i in tqdm(frames, desc=f"lcbc cache ({split_dir.name}, {static_size}/{gripper_size} px)", unit="frame",
                  disable=not progress):
        f = split.frame(i, keys)
        static[i] = resize_view(f["rgb_static"], static_size)
        gripper[i] = resize_view(f["rgb_gripper"], gripper_size)
        robot_obs[i], rel[i], present[i] = f["robot_obs"], f["rel_actions"], True
    with atomic_path(path) as tmp:
        np.savez(tmp, static=static, gripper=gripper, robot_obs=robot_obs, rel_actions=rel, present=present)


def load_bc_data(data_root, scenes, static_size: int, gripper_size: int, split: str = "training",
                 tasks=None, progress: bool = True) -> BCData:
    """The BC data of ``scenes`` (windows of those scenes in ``split``), from the cache (built if missing)."""
    from sim.cache import cache_dir
    from sim.dataset import CalvinSplit

    split_dir = Path(data_root) / split
    sp = CalvinSplit(split_dir)
    have = sorted({w.scene for w in sp.windows if w.scene})
    bad = [s for s in scenes if s not in have]
    if bad:
        raise ValueError(f"scene(s) {', '.join(bad)} not in {split_dir}; its scenes: {', '.join(have) or 'none'}")
    path = cache_dir() / "lcbc" / f"{cache_key(split_dir, static_size, gripper_size)}.npz"
    if not path.is_file():
        build_cache(split_dir, static_size, gripper_size, path, progress)
    with np.load(path) as z:
        arrays = {k: z[k] for k in ("static", "gripper", "robot_obs", "rel_actions", "present")}
    wins = [w for w in sp.windows if w.scene in scenes and (tasks is None or w.task in tasks)]
    missing = [w for w in wins if not arrays["present"][w.start:w.end + 1].all()]
    if missing:
        raise ValueError(f"{len(missing)} windows of {split_dir} reach frames the cache {path} lacks; delete it")
    return BCData(arrays["static"], arrays["gripper"], arrays["robot_obs"], arrays["rel_actions"], wins)
