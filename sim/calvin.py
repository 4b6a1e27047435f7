"""CALVIN's own simulator (calvin_env, optional) behind this project's Gymnasium interface.

    from sim.calvin import CalvinEnv, calvin_missing
    if calvin_missing() is None:
        env = CalvinEnv("D", action_mode="mixed")
        obs, info = env.reset(seed=0, options={"symbolic": 3, "task": "open_drawer"})
        obs, reward, terminated, truncated, info = env.step({"mode": "relative", "action": a})

calvin_env (MIT licence) is not on PyPI: install it from its public repository or from the copy in
``../shared/third_party/calvin_env`` (see the README). This module imports it only when an env is
made. The env is CALVIN's play-table env (``PlayTableSimEnv``) in scene A, B, C or D, with its
static (200 x 200) and gripper (84 x 84) cameras, its robot (the Panda with longer fingers of
CALVIN's data collection) and its scene config; the configs are read from calvin_env's own
``conf/`` folder. The observations are ours: rgb_static, rgb_gripper, robot_obs (15) and
scene_obs (24), as CALVIN defines them (depth on request), except that the blocks' poses always come
in our order (red, blue, pink: sim.state), where calvin_env follows its scene config's (scene A lists
pink, blue, red; C blue, red, pink); stored states given to reset are read in our order too. \
Actions as CALVIN defines them:
relative (scaled TCP deltas in [-1, 1], euler, gripper) or absolute (TCP xyz, euler xyz, gripper),
and ``mixed`` ({"mode": "absolute" | "relative", "action": 7 numbers}) as our env takes them. The
judge is CALVIN's own task oracle (``calvin_env.envs.tasks.Tasks`` with its
``conf/tasks/new_playtable_tasks.yaml``).

With ``segmentation=True`` the observation also holds ``seg_static`` and ``seg_gripper``: our part ids
(sim.parts) of what calvin_env's own camera renders saw, from the same render calls (their
segmentation mask, asked for with link indices). CALVIN's handle bars are part of their drawer and
slide links; they are those links' flat grey pixels (saturation below ``HANDLE_MAX_SATURATION``; the
links' wood is above 60, measured on the A-C demonstration frames), so ``drawer_handle`` and
``slider_handle`` are the bars, as in our simulator, and the rest of the links is ``drawer`` and ``slider``.

reset(options=...) takes at most one of {"robot_obs", "scene_obs"} (a stored state), {"symbolic": 0..191
or a name} (our 192 symbolic states placed in CALVIN's scene: its door and switch ranges read from the
table's joints, table slots and shelf compartments from the scene config's surfaces; the robot at the
scene's initial joints), and, with any, {"task": name}. Without a state option CALVIN's own random
reset. start_task(name) begins a subtask from the current state, as ours does.
"""

from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from sim.defaults import BLOCK_COLORS

SCENES = {"A": "calvin_scene_A", "B": "calvin_scene_B", "C": "calvin_scene_C", "D": "calvin_scene_D"}
MODES = ("absolute", "relative")
ROBOT = ("robot/panda.yaml", "robot/panda_longer_finger.yaml")  # CALVIN's data-collection robot
TASKS_CONFIG = "tasks/new_playtable_tasks.yaml"
COLORS = BLOCK_COLORS  # our scene_obs order of the blocks (sim.state), in every scene
# CALVIN's table links and objects -> our part names (sim.parts)
HANDLE_MAX_SATURATION = 40  # OpenCV HSV: the handle bars' grey is below 10, the links' wood above 60
LINK_PARTS = {"base_link": "desk", "plank_link": "desk", "drawer_link": "drawer_handle", "slide_link": "slider_handle",
              "button_link": "button", "switch_link": "switch", "led_link": "led", "light_link": "lightbulb"}
OBJECT_PARTS = {"block_red": "red_block", "block_blue": "blue_block", "block_pink": "pink_block"}
CALVIN_HELP = ("install CALVIN's simulator: pip install -e ../shared/third_party/calvin_env (or a clone of "
               "github.com/mees/calvin_env) plus its requirements (pip install -e '.[calvin]')")


def block_permutation(object_names) -> np.ndarray:
    """Indices into calvin_env's scene_obs that give ours: calvin_env lists the blocks in its scene
    config's order (A: pink, blue, red; C: blue, red, pink), ours is red, blue, pink everywhere."""
    names = list(object_names)
    idx = list(range(6))
    for color in COLORS:
        j = names.index(f"block_{color}")
        idx += list(range(6 + 6 * j, 12 + 6 * j))
    return np.asarray(idx)


def to_ours(scene_obs, perm: np.ndarray) -> np.ndarray:
    return np.asarray(scene_obs, np.float64)[perm]


def to_calvin(scene_obs, perm: np.ndarray) -> np.ndarray:
    out = np.empty(len(perm))
    out[perm] = np.asarray(scene_obs, np.float64)
    return out


def block_sizes(scene: str) -> dict[str, str]:
    """Each block's size class (small, middle, big) in calvin_env's ``scene``, from its scene config's URDF names."""
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(conf_dir() / "scene" / f"{SCENES[check_scene(scene)]}.yaml")
    out = {}
    for name, obj in cfg.objects.movable_objects.items():
        size = Path(str(obj.file)).stem.split("_")[-1]
        out[name.split("_")[1]] = size
    return out


def calvin_missing() -> str | None:
    """Why calvin_env cannot be used here (None when it can)."""
    import importlib.util

    for mod in ("calvin_env", "hydra", "omegaconf", "gym", "quaternion"):
        if importlib.util.find_spec(mod) is None:
            return f"the module {mod!r} is not installed; {CALVIN_HELP}"
    if not (conf_dir() / "scene").is_dir():
        return f"calvin_env's conf/ folder was not found beside its package ({conf_dir()}); {CALVIN_HELP}"
    return None


def conf_dir() -> Path:
    import importlib.util

    spec = importlib.util.find_spec("calvin_env")
    root = Path(spec.origin).parents[1] if spec and spec.origin else Path(".")
    return Path(os.environ.get("CALVIN_ENV_CONF", root / "conf"))


def check_scene(scene: str) -> str:
    if scene not in SCENES:
        raise ValueError(f"unknown calvin_env scene {scene!r}; choose one of: {', '.join(SCENES)}")
    return scene


def configs(scene: str):
    """(robot, scene, cameras, tasks) configs of calvin_env for ``scene``, resolved."""
    from omegaconf import OmegaConf

    conf = conf_dir()
    load = lambda rel: OmegaConf.load(conf / rel)  # noqa: E731
    robot = load(ROBOT[0])
    over = OmegaConf.to_container(load(ROBOT[1]))
    robot = OmegaConf.merge(robot, {k: v for k, v in over.items() if k != "defaults"})
    root = OmegaConf.create({"data_path": str(conf.parent / "data")})
    root.robot = robot
    root.scene = load(f"scene/{SCENES[check_scene(scene)]}.yaml")
    root.cameras = {"static": load("cameras/cameras/static.yaml"), "gripper": load("cameras/cameras/gripper.yaml")}
    root.tasks = load(TASKS_CONFIG)
    OmegaConf.resolve(root)
    return root.robot, root.scene, root.cameras, root.tasks


def _import_quietly():
    """calvin_env's env module, imported without gym's and hydra's notices on the terminal."""
    import logging
    import warnings

    logging.getLogger("calvin_env").setLevel(logging.WARNING)
    with (warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()),
          contextlib.redirect_stdout(io.StringIO())):
        warnings.simplefilter("ignore")
        import calvin_env.envs.play_table_env as pte
    return pte


def _pedestal_in_own_client() -> None:
    """calvin_env's ``Robot.add_base_cylinder`` makes the robot's white pedestal without a
    ``physicsClientId``, so it lands in the process's first client: the first env made in a process
    gets one pedestal per env made, and every later env has none (its static camera then sees the floor
    where CALVIN's renders show the pedestal, lower left). Replaced here, once per process, by the same
    cylinder made in the robot's own client; a process's first env renders as before."""
    import calvin_env.robot.robot as robot_module

    if getattr(robot_module.Robot.add_base_cylinder, "in_own_client", False):
        return

    def add_base_cylinder(self) -> None:
        import pybullet as p

        pos = np.array(self.base_position, dtype=float)
        pos[2] /= 2
        angle = p.getEulerFromQuaternion(self.base_orientation)[2]
        pos[:2] -= 0.05 * np.array([np.cos(angle), np.sin(angle)])
        shape = p.createVisualShape(shapeType=p.GEOM_CYLINDER, rgbaColor=[1, 1, 1, 1], radius=0.13,
                                    length=self.base_position[2], visualFramePosition=pos.tolist(),
                                    physicsClientId=self.cid)
        p.createMultiBody(baseVisualShapeIndex=shape, physicsClientId=self.cid)

    add_base_cylinder.in_own_client = True
    robot_module.Robot.add_base_cylinder = add_base_cylinder


class CalvinEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scene: str = "D", action_mode: str = "mixed", *, depth: bool = False, seed: int = 0,
                 segmentation: bool = False, fast_render: bool = True) -> None:
        why = calvin_missing()
        if why:
            raise ValueError(f"the calvin env is not available: {why}")
        check_scene(scene)
        if action_mode not in (*MODES, "mixed"):
            raise ValueError(f"unknown action mode {action_mode!r}; choose one of: absolute, relative, mixed")
        import hydra

        pte = _import_quietly()
        _pedestal_in_own_client()

        # the copy in ../shared is not a git checkout; calvin_env only logs its commit
        pte.get_git_commit_hash = lambda path: "unknown"
        robot, scene_cfg, cameras, tasks = configs(scene)
        self.name, self.action_mode, self.depth, self.segmentation = scene, action_mode, depth, segmentation
        self.env = pte.PlayTableSimEnv(robot_cfg=robot, seed=seed, use_vr=False, bullet_time_step=240.0,
                                       cameras=cameras, show_gui=False, scene_cfg=scene_cfg, use_scene_info=True,
                                       use_egl=False, control_freq=30)
        self.tasks = hydra.utils.instantiate(tasks)
        self.scene_cfg = scene_cfg
        self.perm = block_permutation(o.name for o in self.env.scene.movable_objects)
        self._calls = self._register_cameras(fast_render)
        self.observation_space = spaces.Dict({
            "rgb_static": spaces.Box(0, 255, (200, 200, 3), np.uint8),
            "rgb_gripper": spaces.Box(0, 255, (84, 84, 3), np.uint8),
            "robot_obs": spaces.Box(-np.inf, np.inf, (15,), np.float64),
            "scene_obs": spaces.Box(-np.inf, np.inf, (24,), np.float64)})
        self.action_space = spaces.Box(-np.inf, np.inf, (7,), np.float64) if action_mode != "mixed" else spaces.Dict(
            {"mode": spaces.Discrete(2), "action": spaces.Box(-np.inf, np.inf, (7,), np.float64)})
        self.task: str | None = None
        self._start = None
        self._obs = None
        self._limits = self._joint_limits()
        self._lut = self._part_lut() if segmentation else None

    def _register_cameras(self, fast: bool):
        """calvin_env's camera modules render this client through sim.calvin_render: faster, bit for bit
        the same images (``fast``), and keeping the segmentation masks when asked."""
        import pybullet as p

        from sim.calvin_render import FastRender, camera_calls

        calls = camera_calls()
        cid = self.env.cid
        fast_render = FastRender(p, cid, self.env.robot.robot_uid) if fast else None
        calls.register(cid, fast_render, keep_segmentation=self.segmentation)
        self.fast_render = fast_render
        return calls

    def part_mask(self, rgb: np.ndarray) -> np.ndarray:
        """Our part ids of the last render of ``rgb``'s size (its camera), from that render call's segmentation."""
        if not self.segmentation:
            raise ValueError("this env renders no segmentation: make it with segmentation=True")
        h, w = rgb.shape[:2]
        return self._parts(self._calls.masks[(self.env.cid, w, h)], rgb)

    # ------------------------------------------------------------------ geometry from calvin_env
    def _joint_limits(self) -> dict[str, tuple[float, float]]:
        """Upper and lower limits of the table's joints (doors, button, switch), as pybullet has them."""
        p, s = self.env.p, self.env.scene
        out = {}
        for obj in (*s.doors, *s.buttons, *s.switches):
            info = p.getJointInfo(obj.uid, obj.joint_index, physicsClientId=self.env.cid)
            out[info[1].decode()] = (float(info[8]), float(info[9]))
        return out

    def _part_lut(self) -> dict[int, int]:
        """pybullet segmentation value (uid + (link + 1) << 24) -> our part id."""
        from sim.parts import PART_IDS

        p, cid, lut = self.env.p, self.env.cid, {}
        lut[self.env.robot.robot_uid] = PART_IDS["robot"]
        for link in range(p.getNumJoints(self.env.robot.robot_uid, physicsClientId=cid)):
            lut[self.env.robot.robot_uid + ((link + 1) << 24)] = PART_IDS["robot"]
        for obj in self.env.scene.movable_objects:
            if obj.name in OBJECT_PARTS:
                lut[obj.uid] = PART_IDS[OBJECT_PARTS[obj.name]]
                lut[obj.uid + (1 << 24)] = PART_IDS[OBJECT_PARTS[obj.name]]
        for obj in self.env.scene.fixed_objects:
            lut[obj.uid] = PART_IDS["desk"]  # its base link
            for link in range(p.getNumJoints(obj.uid, physicsClientId=cid)):
                name = p.getJointInfo(obj.uid, link, physicsClientId=cid)[12].decode()
                lut[obj.uid + ((link + 1) << 24)] = PART_IDS[LINK_PARTS.get(name, "desk")]
        return lut

    def _parts(self, raw: np.ndarray, rgb: np.ndarray) -> np.ndarray:
        """Our part ids of a render's link segmentation ``raw``; ``rgb`` (the same render) tells the
        handle bars from the rest of their links."""
        import cv2

        from sim.parts import PART_IDS

        out = np.zeros(raw.shape, np.uint8)
        for value in np.unique(raw):
            if value >= 0:
                out[raw == value] = self._lut.get(int(value), self._lut.get(int(value) & ((1 << 24) - 1), 0))
        wood = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)[..., 1] >= HANDLE_MAX_SATURATION
        for bar, link in (("drawer_handle", "drawer"), ("slider_handle", "slider")):
            out[(out == PART_IDS[bar]) & wood] = PART_IDS[link]
        return out

    def _surface(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = (np.asarray(v, float) for v in self.scene_cfg.surfaces[name])
        return lo, hi

    def symbolic_scene_obs(self, key, rng: np.random.Generator) -> np.ndarray:
        """scene_obs of one of our symbolic states in this CALVIN scene."""
        from sim.start_states import SYMBOLIC_YAW, symbolic_state

        st = symbolic_state(key)
        obs = np.zeros(24)
        slide, drawer, switch = (self._limits[k][1] for k in ("base__slide", "base__drawer", "base__switch"))
        obs[0] = slide if st.slider == "left" else 0.0
        obs[1] = drawer if st.drawer == "open" else 0.0
        obs[3] = switch if st.lightbulb else 0.0
        obs[4], obs[5] = st.lightbulb, st.led
        lo, hi = self._surface("table")
        slots = [np.array([lo[0] + f * (hi[0] - lo[0]), (lo[1] + hi[1]) / 2, lo[2]]) for f in (0.25, 0.75)]
        slots = [slots[i] for i in rng.permutation(2)]
        for color, place in st.blocks:
            if place == "table":
                pos = slots.pop(0)
            else:
                a, b = self._surface(place)
                pos = (a + b) / 2
            k = 6 + 6 * COLORS.index(color)
            obs[k:k + 6] = [*pos, 0.0, 0.0, rng.uniform(*SYMBOLIC_YAW)]
        return obs

    # ------------------------------------------------------------------ gymnasium
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        from sim.env import reset_request

        self.task, kind, value = reset_request(options)
        if kind == "stored":
            raw = self.env.reset(robot_obs=np.asarray(value[0], float), scene_obs=to_calvin(value[1], self.perm))
        elif kind == "symbolic":
            raw = self.env.reset(robot_obs=None,
                                 scene_obs=to_calvin(self.symbolic_scene_obs(value, self.np_random), self.perm))
        else:
            raw = self.env.reset()
        self._start = self.env.get_info()
        self._obs = self._observe(raw)
        return self._obs, self._info([])

    def step(self, action):
        if self._start is None:
            raise RuntimeError("call reset() before step()")
        action, mode = self._split(action)
        a = np.asarray(action, dtype=float)
        if a.shape != (7,) or not np.isfinite(a).all():
            raise ValueError(f"an action is 7 finite numbers (xyz, euler xyz, gripper), got {action!r}")
        a[6] = 1.0 if a[6] >= 0 else -1.0
        obs, _, _, info = self.env.step(a if mode == "relative" else {"type": "cartesian_abs", "action": a})
        if not (np.isfinite(obs["robot_obs"]).all() and np.isfinite(obs["scene_obs"]).all()):
            return self._obs, 0.0, True, False, {**self._info([]), "failure": "physics blow-up: a non-finite state"}
        self._obs = self._observe(obs)
        done = sorted(self.tasks.get_task_info(self._start, info))
        success = self.task is not None and self.task in done
        return self._obs, float(success), bool(success), False, self._info(done)

    def start_task(self, task: str | None):
        from sim.tasks import check_task

        if self._start is None:
            raise RuntimeError("call reset() before start_task()")
        self.task = check_task(task) if task is not None else None
        self._start = self.env.get_info()
        return self._info([])

    def render(self):
        return None if self._obs is None else self._obs["rgb_static"].copy()

    def __del__(self) -> None:
        if hasattr(self, "env"):
            try:
                self.close()
            except Exception:  # noqa: BLE001 - at interpreter exit modules may be gone
                pass

    def close(self) -> None:
        if getattr(self, "_closed", False):
            return
        if hasattr(self, "_calls"):
            self._calls.unregister(self.env.cid)
        with contextlib.redirect_stdout(io.StringIO()):  # calvin_env prints "disconnecting id ..."
            try:
                self.env.close()
            except Exception:  # noqa: BLE001 - a client already gone
                pass
        self.env.close = lambda: None  # its __del__ closes (and prints) again
        self._closed = True

    # ------------------------------------------------------------------ helpers
    def _split(self, action) -> tuple[Any, str]:
        from sim.env import split_action

        return split_action(action, self.action_mode)

    def _observe(self, raw: dict) -> dict[str, np.ndarray]:
        obs = {"rgb_static": np.asarray(raw["rgb_obs"]["rgb_static"], np.uint8),
               "rgb_gripper": np.asarray(raw["rgb_obs"]["rgb_gripper"], np.uint8),
               "robot_obs": np.asarray(raw["robot_obs"], np.float64), "scene_obs": to_ours(raw["scene_obs"], self.perm)}
        if self.depth:
            obs["depth_static"] = np.asarray(raw["depth_obs"]["depth_static"], np.float32)
            obs["depth_gripper"] = np.asarray(raw["depth_obs"]["depth_gripper"], np.float32)
        if self.segmentation:
            for view in ("static", "gripper"):
                obs[f"seg_{view}"] = self.part_mask(obs[f"rgb_{view}"])
        return obs

    def _info(self, done: list[str]) -> dict[str, Any]:
        return {"completed_tasks": done, "task": self.task, "backend": "calvin_env"}
