"""Rendered simulator states with ground truth, for tuning, benchmarking and testing segmenters.

This is the one segmenters module that uses the simulator (imported inside functions), to make
data: library code never imports it. Two kinds of state:

- ``make_renders``: a fixed, seeded set per scene for mask quality. Each state is a random reset
  (``sim.start_states.random_scene_obs``) with the robot's TCP put (by IK, pointing down, random
  yaw) 10 to 28 cm above an object of interest, with a random sideways offset, so that the
  gripper camera sees that object at varying sizes and positions, sometimes only in part. One
  state in ten keeps the robot at the neutral pose. Aims cycle through ``AIMS``.
- ``first_step_states``: first frames of the tasks that name no block, with the block the task
  is about known, for measuring block-choice rules (segmenters.block_choice).
- ``demo_states``: frames of a data set's demonstrations (sim.demos.collect), re-rendered from their
  recorded robot_obs and scene_obs with ground truth: the states a policy meets, including the
  close-ups of grasping and carrying that the aimed states above (10-28 cm) never show.

Renders are cached as .npz under the project cache ($SEARCH_POLICY_CACHE or
~/.cache/search-policy), keyed by the request and a hash of the simulator's source and scene
files, and written atomically.
"""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from sim.tasks import BLOCK_COLORS, BLOCKS, OBJECTS

FORMAT = 1
AIMS: tuple[str, ...] = (*OBJECTS, "neutral")
ARRAYS = ("rgb_static", "seg_static", "rgb_gripper", "seg_gripper", "robot_obs", "scene_obs")
FIRST_STEP_TASKS: tuple[str, ...] = ("place_in_slider", "place_in_drawer", "stack_block", "unstack_block",
                                     "push_into_drawer")


@dataclass
class RenderSet:
    """N rendered states: per-state labels and image arrays (both views, RGB and part ids)."""

    scene: np.ndarray  # (N,) scene name
    aim: np.ndarray  # (N,) what the gripper was aimed at (an object, "neutral", or a task's true block)
    rgb_static: np.ndarray  # (N, 200, 200, 3) uint8
    seg_static: np.ndarray  # (N, 200, 200) uint8 part ids (sim.parts.PART_IDS)
    rgb_gripper: np.ndarray  # (N, 84, 84, 3) uint8
    seg_gripper: np.ndarray  # (N, 84, 84) uint8
    robot_obs: np.ndarray  # (N, 15)
    scene_obs: np.ndarray  # (N, 24)

    def __len__(self) -> int:
        return len(self.scene)

    def rgb(self, view: str) -> np.ndarray:
        return self.rgb_static if view == "static" else self.rgb_gripper

    def seg(self, view: str) -> np.ndarray:
        return self.seg_static if view == "static" else self.seg_gripper

    def digest(self) -> str:
        """Hash of every array: two sets with one digest hold the same renders."""
        h = hashlib.sha1()
        for key in ("scene", "aim", *ARRAYS):
            arr = np.ascontiguousarray(getattr(self, key))
            h.update(f"{key}{arr.dtype}{arr.shape}".encode())
            h.update(arr.tobytes())
        return h.hexdigest()[:12]

    def subset(self, index) -> "RenderSet":
        return RenderSet(**{k: getattr(self, k)[index] for k in ("scene", "aim", *ARRAYS)})

    @staticmethod
    def concat(sets: Sequence["RenderSet"]) -> "RenderSet":
        return RenderSet(**{k: np.concatenate([getattr(s, k) for s in sets]) for k in ("scene", "aim", *ARRAYS)})


# --------------------------------------------------------------------------- robot poses
def robot_obs_at(world, pos, yaw: float = 0.0, width: float = 0.08) -> tuple[np.ndarray, float]:
    """robot_obs with the TCP at ``pos`` pointing down (joints from IK), gripper ``width``; and the
    distance (m) by which the reached TCP misses ``pos``."""
    from sim import state as S
    from sim.robot import NEUTRAL_JOINTS, TCP_LINK

    p, uid = world.p, world.robot.uid
    quat = p.getQuaternionFromEuler([np.pi, 0.0, yaw])
    for j, q in enumerate(NEUTRAL_JOINTS):
        p.resetJointState(uid, j, q)
    for _ in range(20):
        q = p.calculateInverseKinematics(uid, TCP_LINK, list(pos), quat, maxNumIterations=200, residualThreshold=1e-6)
        for j in range(7):
            p.resetJointState(uid, j, q[j])
    reached = np.array(p.getLinkState(uid, TCP_LINK, computeForwardKinematics=True)[4])
    obs = world.neutral_robot_obs.copy()
    obs[S.ARM_JOINTS] = q[:7]
    obs[S.GRIPPER_WIDTH] = width
    obs[S.GRIPPER_ACTION] = 1.0 if width > 0.07 else -1.0
    return obs, float(np.linalg.norm(reached - np.asarray(pos)))


def object_position(world, scene_obs: np.ndarray, name: str) -> np.ndarray:
    """World position of an object of interest in the state ``scene_obs`` (set on ``world``)."""
    from sim import state as S
    from sim.parts import DESK_LINKS

    if name in BLOCKS:
        return np.asarray(scene_obs[S.block_slice(name[: -len("_block")])][:3], dtype=float)
    return np.array(world.p.getLinkState(world.desk, DESK_LINKS[name], computeForwardKinematics=True)[4])


def _render(world) -> dict[str, np.ndarray]:
    st = world.render_static(segmentation=True)
    gr = world.render_gripper(segmentation=True)
    return {"rgb_static": st["rgb"], "seg_static": st["seg"], "rgb_gripper": gr["rgb"], "seg_gripper": gr["seg"],
            "robot_obs": world.robot_obs(), "scene_obs": world.scene_obs()}


def _stack(scene: str, aims: list[str], rows: list[dict]) -> RenderSet:
    return RenderSet(scene=np.array([scene] * len(rows)), aim=np.array(aims),
                     **{k: np.stack([r[k] for r in rows]) for k in ARRAYS})


# --------------------------------------------------------------------- mask-quality set
def make_renders(scene: str, n: int, seed: int, shift=None, randomize=None) -> RenderSet:
    """``n`` states of ``scene`` (see the module docstring); state i uses rng([seed, scene, i]). ``shift``
    (sim.shift_spec): render them under a visual shift (the same states; the shift's noise seeded per state).
    ``randomize`` (sim.randomize, for training renders): each state under its own random shift, drawn with
    rng([seed, scene, i, 0xD0])."""
    from sim.randomize import load_randomization
    from sim.shift_spec import load_shift
    from sim.start_states import random_scene_obs
    from sim.world import DeskWorld

    shift = load_shift(shift)
    rand = load_randomization(randomize)
    if rand is not None and not shift.clean:
        raise ValueError("give a shift (evaluation) or a randomisation (training), not both")
    world = DeskWorld(scene, shift)
    try:
        rows, aims = [], []
        for i in range(n):
            if rand is not None:
                shift = rand.sample(np.random.default_rng([seed, ord(scene[0]), i, 0xD0]), world.scene)
                world.close()
                world = DeskWorld(scene, shift)
            rng = np.random.default_rng([seed, ord(scene[0]), i])
            scene_obs = random_scene_obs(world.scene, rng)
            aim = AIMS[i % len(AIMS)]
            world.set_state(world.neutral_robot_obs, scene_obs)
            robot_obs = world.neutral_robot_obs
            if aim != "neutral":
                target = object_position(world, scene_obs, aim)
                pos = target + [rng.uniform(-0.06, 0.06), rng.uniform(-0.06, 0.06), rng.uniform(0.10, 0.28)]
                robot_obs, _ = robot_obs_at(world, pos, yaw=rng.uniform(-np.pi / 2, np.pi / 2))
            world.set_state(robot_obs, scene_obs)
            row = _render(world)
            if not shift.clean:  # an evaluation shift or this state's random one
                noise = np.random.default_rng([seed, ord(scene[0]), i, 0x5E1F7])
                row["rgb_static"] = shift.apply_image(row["rgb_static"], noise)
                row["rgb_gripper"] = shift.apply_image(row["rgb_gripper"], noise)
            rows.append(row)
            aims.append(aim)
        return _stack(scene, aims, rows)
    finally:
        world.close()


# ------------------------------------------------------------ first steps of block-free tasks
def _block_on(scene_spec, color: str, surface_z: float) -> float:
    return surface_z + scene_spec.block_extent(color)[2] / 2 + 1e-4


def _free_robot(world, rng) -> np.ndarray:
    """Neutral pose half of the time, else the TCP somewhere above the table, pointing down."""
    if rng.random() < 0.5:
        return world.neutral_robot_obs
    (x0, x1), (y0, y1) = world.scene.table_box
    pos = [rng.uniform(x0 - 0.1, x1), rng.uniform(y0 - 0.05, y1 + 0.1), rng.uniform(0.52, 0.68)]
    return robot_obs_at(world, pos, yaw=rng.uniform(-np.pi / 2, np.pi / 2))[0]


def _first_step(world, task: str, rng) -> tuple[np.ndarray, np.ndarray, str]:
    """(robot_obs, scene_obs, true block) of a first frame of ``task``."""
    from sim import state as S
    from sim.desk import TABLE_TOP_Z
    from sim.start_states import random_scene_obs

    spec = world.scene
    on_table = lambda obs, c: abs(obs[S.block_slice(c)][2] - _block_on(spec, c, TABLE_TOP_Z)) < 1e-3  # noqa: E731
    for _ in range(1000):
        scene_obs = random_scene_obs(spec, rng)
        table = [c for c in BLOCK_COLORS if on_table(scene_obs, c)]
        if task in ("place_in_slider", "place_in_drawer", "stack_block"):
            # the robot holds one block (these tasks follow a lift in CALVIN's chains) above the table;
            # stack_block needs another block on the table to stack onto
            color = BLOCK_COLORS[rng.integers(3)]
            if task == "stack_block" and not [c for c in table if c != color]:
                continue
            (x0, x1), (y0, y1) = spec.table_box
            pos = [rng.uniform(x0, x1), rng.uniform(y0, y1 + 0.05), rng.uniform(0.50, 0.62)]
            width = spec.block_extent(color)[1] - 0.001
            robot_obs, miss = robot_obs_at(world, pos, yaw=0.0, width=width)
            if miss > 0.01:
                continue
            scene_obs[S.block_slice(color)] = [*pos, 0.0, 0.0, 0.0]  # yaw 0: the fingers close along y
            if task == "place_in_drawer":
                scene_obs[S.DRAWER] = rng.uniform(0.12, spec.drawer_range)
            return robot_obs, scene_obs, f"{color}_block"
        if task == "unstack_block":
            # one table block carries another; the top one is the task's block
            if not table:
                continue
            bottom = table[rng.integers(len(table))]
            top = [c for c in BLOCK_COLORS if c != bottom][rng.integers(2)]
            pose = scene_obs[S.block_slice(bottom)]
            z = TABLE_TOP_Z + spec.block_extent(bottom)[2] + spec.block_extent(top)[2] / 2 + 1e-4
            scene_obs[S.block_slice(top)] = [pose[0], pose[1], z, 0.0, 0.0, pose[5] + rng.uniform(-0.4, 0.4)]
            return _free_robot(world, rng), scene_obs, f"{top}_block"
        if task == "push_into_drawer":
            # the drawer open, exactly one block on the table (the one pushed in)
            if len(table) != 1:
                continue
            scene_obs[S.DRAWER] = rng.uniform(0.12, spec.drawer_range)
            return _free_robot(world, rng), scene_obs, f"{table[0]}_block"
        raise ValueError(f"unknown first-step task {task!r}; choose one of: {', '.join(FIRST_STEP_TASKS)}")
    raise RuntimeError(f"no first-step state for {task!r} in scene {spec.name} after 1000 tries")


def first_step_states(scene: str, task: str, n: int, seed: int) -> RenderSet:
    """``n`` rendered first frames of a block-free ``task``; ``aim`` holds the block the task is about.

    Note: a block held or stacked this way is set kinematically (no physics step), as stored
    demonstration frames are."""
    from sim.world import DeskWorld

    if task not in FIRST_STEP_TASKS:
        raise ValueError(f"unknown first-step task {task!r}; choose one of: {', '.join(FIRST_STEP_TASKS)}")
    world = DeskWorld(scene)
    try:
        rows, truth = [], []
        for i in range(n):
            rng = np.random.default_rng([seed, ord(scene[0]), FIRST_STEP_TASKS.index(task), i])
            robot_obs, scene_obs, block = _first_step(world, task, rng)
            world.set_state(robot_obs, scene_obs)
            rows.append(_render(world))
            truth.append(block)
        return _stack(scene, truth, rows)
    finally:
        world.close()


# ------------------------------------------------------------------- demonstration frames
def demo_frames(data_root: str | Path, scene: str, n: int, seed: int,
                part: int | None = None) -> list[tuple[int, str, str]]:
    """``n`` frames (or all, if fewer) drawn without replacement from the annotated windows of
    ``scene`` in a data set: sorted (frame id, split, task) with rng([seed, scene, 17]). ``part``
    0 or 1 keeps only the scene's even or odd windows (in data-set order), so that two sets drawn
    with parts 0 and 1 (training and validation renders) share no demonstration."""
    from sim.dataset import CalvinSplit

    root = Path(data_root)
    pool: dict[tuple[int, str], str] = {}
    for split in ("training", "validation"):
        if not (root / split / "manifest.json").is_file() and not (root / split / "ep_start_end_ids.npy").is_file():
            continue
        windows = [w for w in CalvinSplit(root / split).windows if w.scene == scene]
        for k, w in enumerate(windows):
            if part is None or k % 2 == part:
                for i in range(w.start, w.end + 1):
                    pool.setdefault((i, split), w.task)
    if not pool:
        raise ValueError(f"{root} holds no annotated windows of scene {scene!r} (make a data set with "
                         f"python -m sim.demos.collect, or pass another data folder)")
    keys = sorted(pool)
    rng = np.random.default_rng([seed, ord(scene[0]), 17])
    pick = np.sort(rng.choice(len(keys), size=min(n, len(keys)), replace=False))
    return [(keys[k][0], keys[k][1], pool[keys[k]]) for k in pick]


def demo_states(data_root: str | Path, scene: str, n: int, seed: int, part: int | None = None,
                randomize=None) -> RenderSet:
    """``demo_frames`` re-rendered with ground truth (``aim`` holds each frame's task); ``randomize``
    (sim.randomize): each frame under its own random shift, drawn with rng([seed, scene, frame, 0xD0])."""
    from sim.dataset import CalvinSplit, dataset_env
    from sim.randomize import load_randomization
    from sim.world import DeskWorld

    rand = load_randomization(randomize)
    picks = demo_frames(data_root, scene, n, seed, part)
    splits = {sp: CalvinSplit(Path(data_root) / sp) for sp in {sp for _, sp, _ in picks}}
    if dataset_env(Path(data_root) / "training") == "calvin":  # recorded in calvin_env: re-rendered there
        if rand is not None:
            raise ValueError("randomisations apply to the look-alike's renders only, not to a calvin_env data set")
        from sim.demos.calvin_world import CalvinWorld

        world = CalvinWorld(scene, segmentation=True)
    else:
        world = DeskWorld(scene)
    try:
        rows = []
        for i, sp, _task in picks:
            if rand is not None:
                shift = rand.sample(np.random.default_rng([seed, ord(scene[0]), i, 0xD0]), world.scene)
                world.close()
                world = DeskWorld(scene, shift)
            f = splits[sp].frame(i, keys=("robot_obs", "scene_obs"))
            world.set_state(f["robot_obs"], f["scene_obs"])
            row = _render(world)
            if rand is not None:
                noise = np.random.default_rng([seed, ord(scene[0]), i, 0x5E1F7])
                row["rgb_static"] = shift.apply_image(row["rgb_static"], noise)
                row["rgb_gripper"] = shift.apply_image(row["rgb_gripper"], noise)
            rows.append(row)
        return _stack(scene, [t for _, _, t in picks], rows)
    finally:
        world.close()


def load_demo_states(data_root: str | Path, scenes: Iterable[str], n: int, seed: int,
                     cache: bool = True, part: int | None = None, randomize=None) -> RenderSet:
    """``demo_states`` per scene, from the cache when there (keyed by the data set's manifests too, and
    by the randomisation's identity)."""
    import json

    from sim.randomize import load_randomization

    rand = load_randomization(randomize)
    root = Path(data_root)
    data_id = hashlib.sha1()
    for split in ("training", "validation"):
        m = root / split / "manifest.json"
        if m.is_file():
            data_id.update(m.read_bytes())
    sets = []
    for scene in scenes:
        make = lambda scene=scene: demo_states(root, scene, n, seed, part, rand)  # noqa: E731
        request = (scene, n, seed, data_id.hexdigest()[:16]) + (() if part is None else (part,))
        if rand is not None:
            request += (json.dumps(rand.identity(), sort_keys=True),)
        sets.append(_cached("demo-states", request, make) if cache else make())
    return RenderSet.concat(sets)


# ------------------------------------------------------------------------------ caching
def sim_fingerprint() -> str:
    """Hash of the simulator's Python sources and scene files: renders change only when these do."""
    import sim

    root = Path(sim.__file__).parent
    h = hashlib.sha1()
    for path in sorted([*root.glob("*.py"), *root.glob("scenes/*.json")]):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


def _cache_path(kind: str, request: tuple) -> Path:
    from sim.cache import cache_dir

    key = hashlib.sha1(repr((FORMAT, kind, request, sim_fingerprint())).encode()).hexdigest()[:16]
    return cache_dir() / "segmentation" / f"{kind}-{key}.npz"


def _cached(kind: str, request: tuple, make) -> RenderSet:
    from sim.cache import atomic_write_bytes

    path = _cache_path(kind, request)
    if path.exists():
        with np.load(path) as data:
            return RenderSet(**{k: data[k] for k in data.files})
    out = make()
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: getattr(out, k) for k in ("scene", "aim", *ARRAYS)})
    atomic_write_bytes(path, buf.getvalue())
    return out


def load_renders(scenes: Iterable[str], n: int, seed: int, cache: bool = True, shift=None,
                 randomize=None) -> RenderSet:
    """The mask-quality set: ``n`` states per scene, from the cache when there; ``shift``: under a visual shift;
    ``randomize``: each state under a random one (training renders, sim.randomize)."""
    import json

    from sim.randomize import load_randomization
    from sim.shift_spec import load_shift

    shift = load_shift(shift)
    rand = load_randomization(randomize)
    sets = []
    for scene in scenes:
        make = lambda scene=scene: make_renders(scene, n, seed, shift, rand)  # noqa: E731
        request = (scene, n, seed) if shift.clean else (scene, n, seed, json.dumps(shift.identity(), sort_keys=True))
        if rand is not None:
            request += ("random", json.dumps(rand.identity(), sort_keys=True))
        sets.append(_cached("renders", request, make) if cache else make())
    return RenderSet.concat(sets)


def load_first_steps(scenes: Iterable[str], tasks: Iterable[str], n: int, seed: int,
                     cache: bool = True) -> dict[str, RenderSet]:
    """task -> first-step states of that task, ``n`` per scene, from the cache when there."""
    out = {}
    for task in tasks:
        sets = []
        for scene in scenes:
            make = lambda scene=scene, task=task: first_step_states(scene, task, n, seed)  # noqa: E731
            sets.append(_cached("first-steps", (scene, task, n, seed), make) if cache else make())
        out[task] = RenderSet.concat(sets)
    return out


def mixed_renders(scenes: Iterable[str], per_scene: int, seed: int, demo_share: float = 0.0,
                  data: str | Path = "", part: int = 0, randomize=None) -> RenderSet:
    """``per_scene`` states of each scene: aimed states (``load_renders``), and with ``demo_share`` > 0
    that share of them demonstration frames of the data set ``data`` re-rendered (``load_demo_states``;
    in calvin_env when the data set was recorded there; ``part`` 0 / 1: even / odd windows, so training
    and validation share no demonstration). ``randomize`` (sim.randomize): each state under a random
    visual shift (training renders only)."""
    from tqdm import tqdm

    n_demo = int(round(per_scene * demo_share))
    sets = []
    for s in tqdm(list(scenes), desc=f"render {per_scene}/scene seed {seed}", leave=False):
        if per_scene - n_demo > 0:
            sets.append(load_renders([s], per_scene - n_demo, seed, randomize=randomize))
        if n_demo:
            sets.append(load_demo_states(data, [s], n_demo, seed, part=part, randomize=randomize))
    return RenderSet.concat(sets)


def data_digest(data_root: str | Path) -> str:
    """A short digest of a data set's split manifests (what a training run's settings name it by); the
    folder's name when it has no manifest of ours."""
    h = hashlib.sha1()
    root = Path(data_root)
    found = False
    for split in ("training", "validation"):
        m = root / split / "manifest.json"
        if m.is_file():
            h.update(m.read_bytes())
            found = True
    return h.hexdigest()[:12] if found else root.resolve().name
