"""The mask index: the object mask of every frame of every annotated window, both views, computed once.

For a data-set split (scenes A-C, ``training/``) and a segmenter, each annotated window gets its
object of interest (the task's object; for tasks that name no block, the block the demonstration
moved, read off the recorded scene_obs: offline labelling of one's own demonstrations, not live
privileged state). Every frame of the window is segmented in both views with that object's query
and stored bit-packed, together with the frame's recorded actions, relative actions and robot_obs.
A segmenter that reads ground-truth part ids (the oracle) takes them from the frames when the data
set stored them (``collect --segmentation``) and otherwise renders each frame's state again.

The index is cached under ``$SEARCH_POLICY_CACHE/index/<key>`` where the key hashes the split's
identity (its manifest, which holds a digest of each recording's frames, or a real CALVIN
folder's annotation and episode files) and the
segmenter's identity (name, options, the content of any file an option names). A changed data
set or segmenter gives a new key, so a stale index is never read. Building runs in worker
processes with a progress bar; finished chunks are kept, so a killed build resumes.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from policy.similarity import pack, popcount
from sim.cache import atomic_path, file_digest
from sim.defaults import BLOCK_COLORS

FORMAT_VERSION = 1
CHUNK_WINDOWS = 8
KEYS = ("rgb_static", "rgb_gripper", "actions", "rel_actions", "robot_obs", "scene_obs")


@dataclass(frozen=True)
class IndexedWindow:
    """One annotated demonstration window in the index; rows [row, row + length) hold its frames."""

    task: str
    scene: str
    instruction: str
    start: int
    end: int
    block: str | None  # colour of the block the window is about ("red"), None for tasks without one
    block_size: str | None  # "small" / "middle" / "big" in the window's scene
    row: int
    length: int


def split_identity(split_dir: Path) -> dict[str, Any]:
    """What identifies a split's content: our manifest, or a real CALVIN folder's index files."""
    split_dir = Path(split_dir)
    manifest = split_dir / "manifest.json"
    if manifest.is_file():
        return {"manifest": file_digest(manifest)}
    files = [split_dir / "lang_annotations" / "auto_lang_ann.npy", split_dir / "ep_start_end_ids.npy"]
    return {f.name: file_digest(f) for f in files if f.is_file()}


def segmenter_identity(segmenter) -> dict[str, Any]:
    """The segmenter's identity, plus the content hash of any file an option points to (e.g. hsv params)."""
    ident = dict(segmenter.identity())
    for k, v in list(ident.items()):
        if isinstance(v, str) and v and os.path.isfile(v):
            ident[f"{k}#sha1"] = file_digest(Path(v))
    return ident


def index_key(split_dir: Path, segmenter_spec_identity: dict) -> str:
    blob = json.dumps({"v": FORMAT_VERSION, "split": split_identity(split_dir), "segmenter": segmenter_spec_identity},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def moved_block(scene_obs: np.ndarray) -> str:
    """The block whose position changed most over a window's recorded scene_obs (T, 24)."""
    from sim import state as S

    moves = []
    for color in BLOCK_COLORS:
        pos = scene_obs[:, S.block_slice(color)][:, :3]
        moves.append(float(np.linalg.norm(pos - pos[0], axis=1).max()))
    return BLOCK_COLORS[int(np.argmax(moves))]


def window_block(task: str, scene_obs: np.ndarray) -> str | None:
    from sim.tasks import BLOCK_FREE_TASKS
    from sim.tasks import task_block

    named = task_block(task)
    if named is not None:
        return named
    if task in BLOCK_FREE_TASKS:
        return moved_block(scene_obs)
    return None


# ----------------------------------------------------------------------------------------- build
def _segment_window(split, segmenter, window, seg_world) -> dict[str, np.ndarray | str | None]:
    from segmenters.base import Query
    from sim.dataset import SEG_KEYS
    from sim.tasks import BLOCK_FREE_TASKS, primary_object

    wants_seg = "seg" in segmenter.requirements.inputs
    stored = wants_seg and stored_segmentation(split)
    keys = KEYS + (SEG_KEYS if stored else ())
    frames = [split.frame(i, keys) for i in range(window.start, window.end + 1)]
    stack = {k: np.stack([f[k] for f in frames]) for k in keys}
    block = window_block(window.task, stack["scene_obs"])
    obj = primary_object(window.task, f"{block}_block" if window.task in BLOCK_FREE_TASKS else None)
    query = Query(obj, window.instruction, window.task)
    extras: dict[str, dict] = {"static": {}, "gripper": {}}
    if stored:  # recorded with the frames (collect --segmentation)
        extras = {v: {"seg": stack[f"seg_{v}"]} for v in ("static", "gripper")}
    elif wants_seg:  # rendered again from each frame's state
        segs = {"static": [], "gripper": []}
        for ro, so in zip(stack["robot_obs"], stack["scene_obs"]):
            seg_world.set_state(ro, so)
            segs["static"].append(seg_world.render_static(segmentation=True)["seg"])
            segs["gripper"].append(seg_world.render_gripper(segmentation=True)["seg"])
        extras = {v: {"seg": np.stack(s)} for v, s in segs.items()}
    out: dict[str, Any] = {"block": block}
    for view in ("static", "gripper"):
        masks = segmenter.segment_batch(stack[f"rgb_{view}"], view, query, extras[view] or None)
        bits = pack(masks)
        out[f"{view}_bits"], out[f"{view}_area"] = bits, popcount(bits)
    for k in ("actions", "rel_actions", "robot_obs"):
        out[k] = stack[k].astype(np.float64)
    return out


def stored_segmentation(split) -> bool:
    """Whether a split's frames hold their ground-truth part ids (a data set built with
    ``collect --segmentation``, by its manifest's settings; CALVIN's own data never does)."""
    return _stored_segmentation(str(split.dir))


@functools.lru_cache(maxsize=4)
def _stored_segmentation(split_dir: str) -> bool:  # read once per split, not once per window
    path = Path(split_dir) / "manifest.json"
    if not path.is_file():
        return False
    return bool(json.loads(path.read_text()).get("settings", {}).get("segmentation"))


def _seg_world(env: str, scene: str):
    """A world that renders ground-truth part ids of stored states, in the simulator that recorded them."""
    if env == "calvin":
        from sim.demos.calvin_world import CalvinWorld

        return CalvinWorld(scene, segmentation=True)
    from sim.world import DeskWorld

    return DeskWorld(scene)


@functools.lru_cache(maxsize=2)
def _worker_split(split_dir: str):
    from sim.dataset import CalvinSplit

    return CalvinSplit(split_dir)


_SEGMENTERS: dict[str, Any] = {}  # this process's segmenters by spec, during a build


def _worker_segmenter(spec: str):
    """One segmenter per worker process and spec, kept across its chunks: a learned one loads its
    weights and compiles its runtime once, not once per chunk (a window's masks do not depend on
    what the segmenter saw before; the chunks of one build already shared it). A build in this
    process uses the segmenter its caller parsed."""
    if spec not in _SEGMENTERS:
        from segmenters.registry import from_spec

        _SEGMENTERS[spec] = from_spec(spec)
    return _SEGMENTERS[spec]


_worker_segmenter.cache_clear = _SEGMENTERS.clear  # type: ignore[attr-defined]


def _build_chunk(args) -> int:
    """Worker: segment the windows of one chunk and write them to ``path`` (atomically)."""
    split_dir, spec, scene_of, windows, path, env = args
    import time

    import torch

    t0 = time.perf_counter()
    torch.set_num_threads(1)
    split, segmenter = _worker_split(split_dir), _worker_segmenter(spec)
    worlds: dict[str, Any] = {}
    parts = []
    for w in windows:
        seg_world = None
        if "seg" in segmenter.requirements.inputs and not stored_segmentation(split):
            scene = scene_of[w.start]
            seg_world = worlds.get(scene) or worlds.setdefault(scene, _seg_world(env, scene))
        parts.append(_segment_window(split, segmenter, w, seg_world))
    for world in worlds.values():
        world.close()
    arrays = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k != "block"}
    arrays["blocks"] = np.array([p["block"] or "" for p in parts])
    arrays["seconds"] = np.array(time.perf_counter() - t0)  # this chunk's wall time, kept across resumed builds
    with atomic_path(Path(path)) as tmp:
        np.savez(tmp, **arrays)
    return len(windows)


def chunk_seconds(chunks: list[Path]) -> dict:
    """The chunks' own wall times summed (``chunk_seconds``), or None when a chunk predates them, and
    how many chunks were timed (``chunks_timed`` of ``chunks``)."""
    times = []
    for c in chunks:
        with np.load(c) as z:
            times.append(float(z["seconds"]) if "seconds" in z.files else None)
    timed = [t for t in times if t is not None]
    return {"chunk_seconds": round(sum(timed), 2) if len(timed) == len(times) else None,
            "chunks_timed": len(timed), "chunks": len(times)}


def _assemble(folder: Path, chunks: list[Path], windows, scene_sizes: dict[str, dict[str, str]], meta: dict) -> None:
    parts = [dict(np.load(c)) for c in chunks]
    arrays = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k not in ("blocks", "seconds")}
    blocks = [str(b) or None for p in parts for b in p["blocks"]]
    rows, row = [], 0
    for w, b in zip(windows, blocks):
        n = w.end - w.start + 1
        rows.append(IndexedWindow(w.task, w.scene, w.instruction, w.start, w.end, b,
                                  scene_sizes[w.scene][b] if b else None, row, n))
        row += n
    write_index(folder, rows, arrays, meta)


ARRAYS = ("static_bits", "static_area", "gripper_bits", "gripper_area", "actions", "rel_actions", "robot_obs")


def write_index(folder: Path, windows: list[IndexedWindow], arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Write an index folder atomically (a sibling folder renamed into place)."""
    from dataclasses import asdict

    missing = [k for k in ARRAYS if k not in arrays]
    if missing:
        raise ValueError(f"index arrays missing: {missing}")
    folder = Path(folder)
    tmp = folder.with_name(folder.name + ".assemble")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for k in ARRAYS:
        np.save(tmp / f"{k}.npy", arrays[k])
    (tmp / "windows.json").write_text(json.dumps([asdict(w) for w in windows]))
    (tmp / "meta.json").write_text(json.dumps(meta, indent=1, default=str))
    shutil.rmtree(folder, ignore_errors=True)
    os.replace(tmp, folder)


def with_block_variants(tasks) -> list[str]:
    """``tasks`` plus, for each task that names a block, the same task with every other colour (the
    policy may match a live block to another colour of the same size in a searched scene)."""
    from sim.tasks import TASKS, task_block

    out = set(tasks)
    for t in tasks:
        named = task_block(t)
        if named is not None:
            out.update(t.replace(f"_{named}_", f"_{c}_") for c in BLOCK_COLORS)
    return [t for t in TASKS if t in out] + sorted(out - set(TASKS))


def build_index(data_root: str | os.PathLike, segmenter_spec: str, *, tasks=None, scenes=None, workers: int = 1,
                cache: Path | None = None, quiet: bool = False, executor: str = "local",
                address: str | None = None, segmenter=None) -> "MaskIndex":
    """Load the index of ``data_root``'s training split for ``segmenter_spec``, building it if needed.

    ``tasks``: index only these tasks' windows (a run that evaluates a few tasks waits only for
    theirs); None: every window. Windows are segmented in chunks of one task each, kept under
    ``<key>.partial/`` until the full index is assembled, so a killed build resumes and an index of
    other tasks later reuses what was built. ``scenes``: index only these scenes' windows (a run that
    searches two of the training scenes waits only for theirs; their chunks are kept apart from the
    every-scene ones). A subset whose full index exists gets the full one.
    Rows are ordered by task (sim.tasks order), then by data order. Chunks are built by
    ``sim.executor`` (local processes, or Ray: then the data set and the cache must be on a file
    system every node sees)."""
    from segmenters.registry import from_spec
    from sim.cache import cache_dir
    from sim.dataset import CalvinSplit, dataset_env
    from sim.scene_spec import load_scene
    from sim.tasks import TASKS

    split_dir = Path(data_root) / "training"
    env = dataset_env(split_dir)
    split = CalvinSplit(split_dir)
    segmenter = segmenter if segmenter is not None else from_spec(segmenter_spec)
    ident = segmenter_identity(segmenter)
    key = index_key(split_dir, ident)
    root = Path(cache) if cache else cache_dir() / "index"
    full_folder = root / key
    every = [w for w in split.windows if w.scene is not None]
    if not every:
        raise ValueError(f"{split_dir} has no annotated windows with a known scene (scene_info.npy)")
    present = {w.task for w in every}
    order = [t for t in TASKS if t in present] + sorted(present - set(TASKS))
    chosen = order
    if tasks is not None:
        asked = list(dict.fromkeys(tasks))
        unknown = [t for t in asked if t not in present]
        if unknown:
            raise ValueError(f"task(s) {', '.join(unknown)} have no annotated window in {split_dir}; "
                             f"its tasks: {', '.join(order)}")
        chosen = [t for t in order if t in set(asked)]
    all_scenes = sorted({w.scene for w in every})
    only = None
    if scenes is not None:
        only = sorted(set(scenes))
        missing = [s for s in only if s not in all_scenes]
        if missing:
            raise ValueError(f"scene(s) {', '.join(missing)} have no annotated window in {split_dir}; "
                             f"its scenes: {', '.join(all_scenes)}")
        if only == all_scenes:
            only = None
    if (full_folder / "meta.json").is_file():
        return MaskIndex(full_folder)
    all_tasks = chosen == order
    full = all_tasks and only is None
    subset = ",".join(chosen) + ("" if only is None else "|" + ",".join(only))
    folder = full_folder if full else root / f"{key}-{hashlib.sha256(subset.encode()).hexdigest()[:8]}"
    if (folder / "meta.json").is_file():
        return MaskIndex(folder)
    if only is not None:
        every = [w for w in every if w.scene in only]
    by_task = {t: [w for w in every if w.task == t] for t in chosen}
    windows = [w for t in chosen for w in by_task[t]]
    indexed = sorted({w.scene for w in every})  # the scenes this index holds
    if env == "calvin":  # recorded in calvin_env: its scenes' blocks
        from sim.calvin import block_sizes

        scene_sizes = {s: block_sizes(s) for s in indexed}
    else:
        scene_sizes = {s: load_scene(s).block_sizes for s in indexed}
    partial = root / f"{key}.partial"
    partial.mkdir(parents=True, exist_ok=True)
    scene_of = {w.start: w.scene for w in windows}
    jobs, chunks = [], []
    for t in chosen:
        for c, lo in enumerate(range(0, len(by_task[t]), CHUNK_WINDOWS)):
            path = partial / (f"{t}-{c:04d}.npz" if only is None else f"{t}-{''.join(only)}-{c:04d}.npz")
            chunks.append(path)
            if not path.is_file():
                jobs.append((str(split_dir), segmenter_spec, scene_of, by_task[t][lo:lo + CHUNK_WINDOWS], path, env))
    # the largest chunks first, so the build does not end on one long chunk while the other workers idle
    jobs.sort(key=lambda j: -sum(w.end - w.start + 1 for w in j[3]))
    from tqdm import tqdm

    bar = tqdm(total=len(windows), initial=len(windows) - sum(len(j[3]) for j in jobs), unit="window",
               desc=f"mask index ({segmenter.label()}{'' if all_tasks else f', {len(chosen)} tasks'}"
                    f"{'' if only is None else ', scenes ' + ','.join(only)})", disable=quiet)
    import time

    from sim.executor import parallel_map

    t0 = time.perf_counter()
    _SEGMENTERS[segmenter_spec] = segmenter  # chunks built in this process use the caller's segmenter
    try:
        for n in parallel_map(_build_chunk, jobs, workers=workers, executor=executor, address=address):
            bar.update(n)
    finally:  # one worker: the chunks ran in this process; its next build loads afresh
        _worker_split.cache_clear()
        _worker_segmenter.cache_clear()
    bar.close()
    meta = {"version": FORMAT_VERSION, "key": key, "data": str(Path(data_root).resolve()), "segmenter": ident,
            "spec": segmenter_spec, "windows": len(windows), "scenes": indexed, "tasks": None if all_tasks else chosen,
            # the wall time of the call that finished the build, and the windows it segmented (a resumed
            # build counts only its last part); chunk_seconds: every chunk's own wall time summed, over
            # every call of a resumed build (one process each)
            "build": {"seconds": round(time.perf_counter() - t0, 2), "workers": workers,
                      "windows_built": sum(len(j[3]) for j in jobs)}}
    meta["build"].update(chunk_seconds(chunks))
    _assemble(folder, chunks, windows, scene_sizes, meta)
    if full:
        shutil.rmtree(partial, ignore_errors=True)
    return MaskIndex(folder)


# ----------------------------------------------------------------------------------------- read
class MaskIndex:
    """A built index, memory-mapped: windows plus per-row packed masks, areas, actions and robot_obs."""

    def __init__(self, folder: str | os.PathLike) -> None:
        self.folder = Path(folder)
        self.meta = json.loads((self.folder / "meta.json").read_text())
        self.windows = [IndexedWindow(**w) for w in json.loads((self.folder / "windows.json").read_text())]
        load = lambda k: np.load(self.folder / f"{k}.npy", mmap_mode="r")  # noqa: E731
        self.static_bits, self.static_area = load("static_bits"), load("static_area")
        self.gripper_bits, self.gripper_area = load("gripper_bits"), load("gripper_area")
        self.actions, self.rel_actions, self.robot_obs = load("actions"), load("rel_actions"), load("robot_obs")

    def __len__(self) -> int:
        return len(self.windows)

    @property
    def rows(self) -> int:
        return int(self.static_area.shape[0])

    def disk_bytes(self) -> int:
        """The index's size on disk (its folder's files)."""
        return sum(f.stat().st_size for f in self.folder.iterdir() if f.is_file())

    def windows_for(self, task: str, scene: str | None = None) -> list[int]:
        return [i for i, w in enumerate(self.windows) if w.task == task and (scene is None or w.scene == scene)]
