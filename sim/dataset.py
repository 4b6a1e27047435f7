"""CALVIN's on-disk layout: a writer for our recordings and a lazy reader for ours or real CALVIN's.

A split folder (``training/`` or ``validation/``) holds one ``episode_%07d.npz`` per frame (global
frame index), ``ep_start_end_ids.npy`` (inclusive start/end frame ids of continuous recordings),
``scene_info.npy`` (scene name -> [first, last] frame) and ``lang_annotations/auto_lang_ann.npy``
(a pickled dict: language/ann, language/task, language/emb, info/indx). Our writer also keeps
``manifest.json``: the recordings committed so far, from which the index files are derived, so
that a killed run resumes without losing or duplicating anything.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from sim.cache import atomic_write_bytes, atomic_write_text

FRAME_KEYS = ("actions", "rel_actions", "robot_obs", "scene_obs", "rgb_static", "rgb_gripper")
DEPTH_KEYS = ("depth_static", "depth_gripper")
SEG_KEYS = ("seg_static", "seg_gripper")  # optional (collect --segmentation): ground-truth part ids
SPLITS = ("training", "validation")
MANIFEST = "manifest.json"
REL_POS_CLIP, REL_ORN_CLIP = 0.02, 0.05


class CorruptFrame(ValueError):
    """A frame file that is missing, truncated or lacks keys."""


def frames_digest(arrays: "Iterator[dict[str, np.ndarray]]") -> str:
    """sha1 (16 hex) of a recording's stored arrays, frame by frame (names, dtypes, shapes, bytes): it goes
    into the manifest, so that anything keyed by the manifest (mask indexes) follows the frames' content."""
    import hashlib

    h = hashlib.sha1()
    for frame in arrays:
        for k in sorted(frame):
            v = np.ascontiguousarray(frame[k])
            h.update(f"{k}\0{v.dtype.str}\0{v.shape}\0".encode())
            h.update(v.tobytes())
    return h.hexdigest()[:16]


def frame_path(split_dir: Path, index: int) -> Path:
    return Path(split_dir) / f"episode_{index:07d}.npz"


def rel_actions(robot_obs: np.ndarray, next_robot_obs: np.ndarray, gripper: float) -> np.ndarray:
    """CALVIN's relative action between two frames: clipped, scaled TCP deltas and the gripper."""
    dpos = np.clip(next_robot_obs[:3] - robot_obs[:3], -REL_POS_CLIP, REL_POS_CLIP) / REL_POS_CLIP
    dorn = (next_robot_obs[3:6] - robot_obs[3:6] + np.pi) % (2 * np.pi) - np.pi
    dorn = np.clip(dorn, -REL_ORN_CLIP, REL_ORN_CLIP) / REL_ORN_CLIP
    return np.concatenate([dpos, dorn, [gripper]])


def frame_arrays(frames, i: int) -> dict[str, np.ndarray]:
    """The arrays stored for frame ``i`` of a recording (actions look at frame i + 1)."""
    f = frames[i]
    nxt = frames[i + 1] if i + 1 < len(frames) else f
    out = {
        "actions": np.concatenate([nxt.robot_obs[:6], [f.gripper_action]]),
        "rel_actions": rel_actions(f.robot_obs, nxt.robot_obs, f.gripper_action),
        "robot_obs": f.robot_obs,
        "scene_obs": f.scene_obs,
        "rgb_static": f.rgb_static,
        "rgb_gripper": f.rgb_gripper,
    }
    if f.depth_static is not None:
        out["depth_static"], out["depth_gripper"] = f.depth_static, f.depth_gripper
    if f.seg_static is not None:
        out["seg_static"], out["seg_gripper"] = f.seg_static, f.seg_gripper
    return out


def frame_file_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """The bytes of a frame's .npz file."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def write_frame(path: Path, arrays: dict[str, np.ndarray]) -> None:
    atomic_write_bytes(path, frame_file_bytes(arrays))


# --------------------------------------------------------------------------- writer
class SplitWriter:
    """Appends recordings to one split folder; everything visible to a reader is committed."""

    def __init__(self, split_dir: Path, settings: dict) -> None:
        self.dir = Path(split_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        path = self.dir / MANIFEST
        if path.exists():
            self.manifest = json.loads(path.read_text())
            if self.manifest["settings"] != settings:
                raise ValueError(f"{self.dir} holds a data set made with other settings "
                                 f"({self.manifest['settings']}); refusing to mix it with {settings}. "
                                 "Use another --out folder.")
        else:
            if any(self.dir.iterdir()):
                raise ValueError(f"{self.dir} is not empty and holds no data set manifest; refusing to write there")
            self.manifest = {"settings": settings, "next_frame": 0, "recordings": []}
            self._save()

    @property
    def done_keys(self) -> set[str]:
        return {r["key"] for r in self.manifest["recordings"]}

    def add(self, key: str, recording, instructions: dict[str, str], frames_written: bool = False,
            digest: str | None = None) -> None:
        """Commit one recording: write its frames (atomically each), then the manifest and index files.

        ``instructions`` maps each window's task to the instruction annotated for it. With
        ``frames_written`` the frames are already in place under their global ids, and ``digest`` is
        their ``frames_digest`` (computed here otherwise).
        """
        if key in self.done_keys:
            return
        start = int(self.manifest["next_frame"])
        entry = {"key": key, "scene": recording.scene, "start": start, "end": start + len(recording.frames) - 1,
                 "windows": [[w.task, start + w.start, start + w.end, instructions[w.task]] for w in recording.windows],
                 "attempts": [list(a) for a in recording.attempts]}
        if recording.frames:
            if not frames_written:
                digest = frames_digest(frame_arrays(recording.frames, i) for i in range(len(recording.frames)))
                for i in range(len(recording.frames)):
                    write_frame(frame_path(self.dir, start + i), frame_arrays(recording.frames, i))
            self.manifest["next_frame"] = start + len(recording.frames)
        else:
            entry["end"] = start - 1
        if digest is not None:
            entry["digest"] = digest
        self.manifest["recordings"].append(entry)
        self._save()

    def _save(self) -> None:
        atomic_write_text(self.dir / MANIFEST, json.dumps(self.manifest, indent=1) + "\n")
        recs = [r for r in self.manifest["recordings"] if r["end"] >= r["start"]]
        ids = np.array([[r["start"], r["end"]] for r in recs], dtype=np.int64).reshape(-1, 2)
        _save_npy(self.dir / "ep_start_end_ids.npy", ids)
        scene_info: dict[str, list[int]] = {}
        for r in recs:
            lo, hi = scene_info.get(r["scene"], [r["start"], r["end"]])
            scene_info[r["scene"]] = [min(lo, r["start"]), max(hi, r["end"])]
        _save_npy(self.dir / "scene_info.npy", np.array(scene_info, dtype=object))
        windows = [w for r in recs for w in r["windows"]]
        ann = {"language": {"ann": [w[3] for w in windows], "task": [w[0] for w in windows]},
               "info": {"indx": [(int(w[1]), int(w[2])) for w in windows],
                        "scene": [r["scene"] for r in recs for _ in r["windows"]]}}
        (self.dir / "lang_annotations").mkdir(exist_ok=True)
        _save_npy(self.dir / "lang_annotations" / "auto_lang_ann.npy", np.array(ann, dtype=object))


def _save_npy(path: Path, arr: np.ndarray) -> None:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=True)
    atomic_write_bytes(path, buf.getvalue())


def add_embeddings(split_dir: Path, encode) -> None:
    """Add ``language/emb`` (N, 1, d) to a split's annotations with ``encode(list[str]) -> (N, d)``."""
    path = Path(split_dir) / "lang_annotations" / "auto_lang_ann.npy"
    ann = np.load(path, allow_pickle=True).item()
    emb = np.asarray(encode(list(ann["language"]["ann"])), dtype=np.float32)
    ann["language"]["emb"] = emb[:, None, :]
    _save_npy(path, np.array(ann, dtype=object))


# --------------------------------------------------------------------------- reader
CALVIN_SCENE_PREFIX = "calvin_scene_"


def dataset_env(split_dir: str | os.PathLike) -> str:
    """Which simulator a split was recorded in: ``calvin-like`` (our look-alike) or ``calvin``
    (calvin_env: our collector's --env calvin, or real CALVIN data, which has no manifest)."""
    path = Path(split_dir) / MANIFEST
    if not path.is_file():
        return "calvin"
    return str(json.loads(path.read_text())["settings"].get("env", "calvin-like"))


def scene_label(name) -> str:
    """A scene name of a split's scene_info: real CALVIN's ``calvin_scene_A`` is ``A``; ours stay as they are."""
    name = str(name)
    return name[len(CALVIN_SCENE_PREFIX):] if name.startswith(CALVIN_SCENE_PREFIX) else name


@dataclass(frozen=True)
class AnnotatedWindow:
    task: str
    instruction: str
    start: int  # inclusive global frame ids
    end: int
    scene: str | None

    def __len__(self) -> int:
        return self.end - self.start + 1


class CalvinSplit:
    """Lazy view of one split folder: annotation windows in memory, frames read on demand."""

    def __init__(self, split_dir: str | os.PathLike) -> None:
        self.dir = Path(split_dir)
        if not self.dir.is_dir():
            raise FileNotFoundError(f"no data-set split at {str(self.dir)!r}")
        ann_path = self.dir / "lang_annotations" / "auto_lang_ann.npy"
        if not ann_path.is_file():
            raise FileNotFoundError(f"{str(self.dir)!r} has no lang_annotations/auto_lang_ann.npy: "
                                    "not a CALVIN-layout split")
        ann = np.load(ann_path, allow_pickle=True).item()
        self.ep_start_end_ids = np.load(self.dir / "ep_start_end_ids.npy", allow_pickle=True).reshape(-1, 2)
        info = self.dir / "scene_info.npy"
        raw = np.load(info, allow_pickle=True).item() if info.is_file() else {}
        # real CALVIN names its scenes calvin_scene_A ... calvin_scene_D: here they are A ... D, as in ours
        self.scene_info: dict[str, list[int]] = {scene_label(k): v for k, v in raw.items()}
        tasks, anns, indx = ann["language"]["task"], ann["language"]["ann"], ann["info"]["indx"]
        scenes = ann["info"].get("scene") or [self.scene_of(int(s)) for s, _ in indx]
        self.windows = [AnnotatedWindow(str(t), str(a), int(s), int(e), None if sc is None else scene_label(sc))
                        for t, a, (s, e), sc in zip(tasks, anns, indx, scenes)]
        self.embeddings = ann["language"].get("emb")

    def scene_of(self, frame: int) -> str | None:
        for name, (lo, hi) in self.scene_info.items():
            if lo <= frame <= hi:
                return str(name)
        return None

    def windows_for(self, task: str | None = None, scene: str | None = None) -> list[AnnotatedWindow]:
        return [w for w in self.windows if (task is None or w.task == task) and (scene is None or w.scene == scene)]

    def tasks(self) -> list[str]:
        return sorted({w.task for w in self.windows})

    def frame(self, index: int, keys: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """Arrays of frame ``index`` (all keys, or ``keys``); a missing or broken file is a CorruptFrame."""
        path = frame_path(self.dir, index)
        try:
            with np.load(path) as z:
                names = keys or tuple(z.files)
                missing = [k for k in names if k not in z.files]
                if missing:
                    raise CorruptFrame(f"{path} lacks key(s) {missing}")
                return {k: z[k] for k in names}
        except FileNotFoundError as e:
            raise CorruptFrame(f"frame file {path} is missing") from e
        except CorruptFrame:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
            raise CorruptFrame(f"frame file {path} is corrupt or truncated: {e}") from e

    def window_frames(self, window: AnnotatedWindow, keys: tuple[str, ...] | None = None,
                      stride: int = 1) -> Iterator[dict[str, np.ndarray]]:
        for i in range(window.start, window.end + 1, stride):
            yield self.frame(i, keys)

    def __len__(self) -> int:
        return int(sum(e - s + 1 for s, e in self.ep_start_end_ids))


def open_dataset(root: str | os.PathLike) -> dict[str, CalvinSplit]:
    """The splits of a data-set folder (training/ and validation/ where present)."""
    root = Path(root)
    splits = {s: CalvinSplit(root / s) for s in SPLITS if (root / s).is_dir()}
    if not splits:
        raise FileNotFoundError(f"{str(root)!r} holds neither training/ nor validation/")
    return splits
