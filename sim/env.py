"""A Gymnasium environment around DeskWorld: CALVIN-like observations, actions and resets.

Observation: rgb_static (200, 200, 3), rgb_gripper (84, 84, 3), robot_obs (15), scene_obs (24),
plus depth and ground-truth segmentation of both views when asked for. Actions: 7 numbers,
relative (CALVIN's scaled deltas in [-1, 1]) or absolute (TCP xyz, euler xyz, gripper); with
action_mode="mixed" each step picks its mode: {"mode": 0 (absolute) or 1 (relative), "action": 7 numbers}
(a search policy that copies recorded actions switches between the two).

reset(options=...) takes at most one of:
  {"robot_obs": ..., "scene_obs": ...}  a stored state (e.g. a demonstration frame)
  {"symbolic": 0..191 or a name}        a symbolic start state, robot at the neutral pose
and, with any of them, {"task": name}: reward 1 and termination when the oracle says it is done.
Without a state option the scene is randomised from the seed (robot at the neutral pose).

start_task(name) begins a new subtask from the current state without moving anything (long-horizon
chains): the oracle then compares against this moment.

info holds "state" (the WorldState the oracle needs), "completed_tasks" (every task completed
since the reset), and "failure" when physics blew up (the episode then terminates).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim import oracle
from sim import state as S
from sim.cameras import GRIPPER, STATIC
from sim.robot import WORKSPACE_HIGH, WORKSPACE_LOW
from sim.start_states import random_scene_obs, symbolic_scene_obs
from sim.tasks import check_task
from sim.world import ACTION_MODES, DeskWorld, PhysicsBlowUp

RESET_OPTIONS = ("robot_obs", "scene_obs", "symbolic", "task")
ENV_ACTION_MODES = (*ACTION_MODES, "mixed")
MIXED_MODES = ("absolute", "relative")  # index = the "mode" entry of a mixed action


def reset_request(options: dict[str, Any] | None) -> tuple[str | None, str, Any]:
    """(task, kind, value) of reset options: kind ``stored`` (value: (robot_obs, scene_obs)), ``symbolic``
    (value: the state's index or name) or ``random`` (value None). Bad options are ValueErrors that name
    the valid ones. Both environments (this one and sim.calvin's) read their options with it."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; valid: {', '.join(RESET_OPTIONS)}")
    task = check_task(options["task"]) if options.get("task") is not None else None
    has_state = "robot_obs" in options or "scene_obs" in options
    if has_state and "symbolic" in options:
        raise ValueError("give either robot_obs/scene_obs or symbolic in reset options, not both")
    if has_state:
        if not ("robot_obs" in options and "scene_obs" in options):
            raise ValueError("a stored-state reset needs both robot_obs and scene_obs")
        return task, "stored", (options["robot_obs"], options["scene_obs"])
    if "symbolic" in options:
        return task, "symbolic", options["symbolic"]
    return task, "random", None


def split_action(action, action_mode: str) -> tuple[Any, str]:
    """(7 numbers, "absolute" | "relative") of an env's action: as given in a fixed mode, or from a mixed
    mode's {"mode": 0 / "absolute" or 1 / "relative", "action": 7 numbers} (both environments take these)."""
    if action_mode != "mixed":
        return action, action_mode
    if not isinstance(action, dict) or set(action) != {"mode", "action"}:
        raise ValueError(f'a mixed-mode action is a dict {{"mode": 0 or 1, "action": 7 numbers}}, got {action!r}')
    mode = action["mode"]
    if isinstance(mode, str) and mode in MIXED_MODES:
        return action["action"], mode
    if mode not in (0, 1):
        raise ValueError(f"mixed-mode action has mode {mode!r}; valid: 0 / 'absolute' or 1 / 'relative'")
    return action["action"], MIXED_MODES[int(mode)]


class CalvinLikeEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scene: str = "A", action_mode: str = "relative", *, depth: bool = False,
                 segmentation: bool = False, render_mode: str | None = None, shift=None) -> None:
        if action_mode not in ENV_ACTION_MODES:
            raise ValueError(f"unknown action mode {action_mode!r}; choose one of: {', '.join(ENV_ACTION_MODES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render mode {render_mode!r}; "
                             f"choose one of: {', '.join(self.metadata['render_modes'])}")
        self.world = DeskWorld(scene, shift)  # shift: sim.shift_spec (textures, light, camera pose; images below)
        self.shift = self.world.shift
        self._shift_rng = np.random.default_rng(0)
        self.scene = self.world.scene
        self.action_mode, self.depth, self.segmentation, self.render_mode = (action_mode, depth, segmentation,
                                                                             render_mode)
        obs = {
            "rgb_static": spaces.Box(0, 255, (STATIC.height, STATIC.width, 3), np.uint8),
            "rgb_gripper": spaces.Box(0, 255, (GRIPPER.height, GRIPPER.width, 3), np.uint8),
            "robot_obs": spaces.Box(-np.inf, np.inf, (S.ROBOT_OBS_DIM,), np.float64),
            "scene_obs": spaces.Box(-np.inf, np.inf, (S.SCENE_OBS_DIM,), np.float64),
        }
        for view, spec in (("static", STATIC), ("gripper", GRIPPER)):
            if depth:
                obs[f"depth_{view}"] = spaces.Box(0, spec.far, (spec.height, spec.width), np.float32)
            if segmentation:
                obs[f"seg_{view}"] = spaces.Box(0, 255, (spec.height, spec.width), np.uint8)
        self.observation_space = spaces.Dict(obs)
        rel = spaces.Box(-1.0, 1.0, (7,), np.float64)
        low = np.concatenate([WORKSPACE_LOW, [-np.pi] * 3, [-1.0]])
        high = np.concatenate([WORKSPACE_HIGH, [np.pi] * 3, [1.0]])
        absolute = spaces.Box(low, high, dtype=np.float64)
        if action_mode == "relative":
            self.action_space = rel
        elif action_mode == "absolute":
            self.action_space = absolute
        else:  # the union of both boxes; the world checks each action against its own mode's range
            self.action_space = spaces.Dict({"mode": spaces.Discrete(2), "action": spaces.Box(
                np.minimum(low, -1.0), np.maximum(high, 1.0), dtype=np.float64)})
        self.task: str | None = None
        self._start = None
        self._obs: dict | None = None
        self._stepped = False  # whether the world's physics client has run since it was built

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        # the shift's sensor noise: its own generator, seeded by the episode (the scene draws from np_random)
        self._shift_rng = np.random.default_rng([0x5E1F7, seed if seed is not None else 0])
        self.task, kind, value = reset_request(options)
        if kind == "stored":
            robot_obs, scene_obs = value
        elif kind == "symbolic":
            robot_obs, scene_obs = self.world.neutral_robot_obs, symbolic_scene_obs(self.scene, value, self.np_random)
        else:
            robot_obs, scene_obs = self.world.neutral_robot_obs, random_scene_obs(self.scene, self.np_random)
        if self._stepped:  # a used client does not step exactly like a new one (DeskWorld.renew)
            self.world.renew()
            self._stepped = False
        self.world.set_state(robot_obs, scene_obs)
        self._start = self.world.snapshot()
        self._obs = self._observe()
        return self._obs, self._info(self._start, [])

    def step(self, action):
        if self._start is None:
            raise RuntimeError("call reset() before step()")
        action, mode = self._split_action(action)
        self._stepped = True
        try:
            self.world.step(action, mode)
        except PhysicsBlowUp as e:
            info = {"state": None, "completed_tasks": [], "failure": f"physics blow-up: {e}"}
            return self._obs, 0.0, True, False, info
        now = self.world.snapshot()
        done = oracle.completed_tasks(self._start, now)
        self._obs = self._observe()
        success = self.task is not None and self.task in done
        return self._obs, float(success), bool(success), False, self._info(now, done)

    def start_task(self, task: str | None):
        """Begin subtask ``task`` from the current state (no reset): the oracle now compares against here."""
        if self._start is None:
            raise RuntimeError("call reset() before start_task()")
        self.task = check_task(task) if task is not None else None
        self._start = self.world.snapshot()
        return self._info(self._start, [])

    def _split_action(self, action) -> tuple[Any, str]:
        return split_action(action, self.action_mode)

    def render(self):
        if self.render_mode == "rgb_array":
            return self._obs["rgb_static"].copy() if self._obs is not None else self.world.render_static()["rgb"]
        return None

    def close(self) -> None:
        self.world.close()

    # ------------------------------------------------------------- helpers
    def _observe(self) -> dict[str, np.ndarray]:
        w = self.world
        st = w.render_static(segmentation=self.segmentation, depth=self.depth)
        gr = w.render_gripper(segmentation=self.segmentation, depth=self.depth)
        obs = {"rgb_static": self.shift.apply_image(st["rgb"], self._shift_rng),
               "rgb_gripper": self.shift.apply_image(gr["rgb"], self._shift_rng),
               "robot_obs": w.robot_obs(), "scene_obs": w.scene_obs()}
        for view, out in (("static", st), ("gripper", gr)):
            if self.depth:
                obs[f"depth_{view}"] = np.clip(out["depth"], 0, (STATIC if view == "static" else GRIPPER).far)
            if self.segmentation:
                obs[f"seg_{view}"] = out["seg"]
        return obs

    def _info(self, state, done: list[str]) -> dict[str, Any]:
        return {"state": state, "completed_tasks": done, "task": self.task}
