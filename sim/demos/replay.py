"""Replay a recorded window's actions from its recorded first frame and ask the oracle again."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from sim import oracle
from sim.dataset import CalvinSplit
from sim.world import DeskWorld, PhysicsBlowUp

ACTION_KEYS = {"relative": "rel_actions", "absolute": "actions"}


def replay_actions(world: DeskWorld, task: str, robot_obs: np.ndarray, scene_obs: np.ndarray,
                   actions: Sequence[np.ndarray], mode: str = "relative", slack: int = 30) -> tuple[bool, int | None]:
    """(success, step of first success) of ``actions`` run from (robot_obs, scene_obs).

    After the actions run out, the last one is repeated for ``slack`` more steps (in relative
    mode with no motion, so only the gripper command is held).
    """
    if mode not in ACTION_KEYS:
        raise ValueError(f"unknown replay mode {mode!r}; choose one of: {', '.join(ACTION_KEYS)}")
    judge = getattr(world, "judge", oracle.is_success)  # a calvin_env world brings CALVIN's own oracle
    world.set_state(robot_obs, scene_obs)
    start = world.snapshot()
    actions = list(actions)
    hold = np.array(actions[-1], dtype=float) if actions else np.array([0, 0, 0, 0, 0, 0, 1.0])
    if mode == "relative":
        hold[:6] = 0.0
    for t, a in enumerate(actions + [hold] * slack):
        try:
            world.step(np.clip(a, -1, 1) if mode == "relative" else a, mode)
        except PhysicsBlowUp:
            return False, None
        if judge(task, start, world.snapshot()):
            return True, t + 1
    return False, None


def replay_window(world: DeskWorld, split: CalvinSplit, window, mode: str = "relative",
                  slack: int = 30) -> tuple[bool, int | None]:
    """Replay an annotated window of a data-set split with its stored actions."""
    key = ACTION_KEYS.get(mode)
    if key is None:
        raise ValueError(f"unknown replay mode {mode!r}; choose one of: {', '.join(ACTION_KEYS)}")
    first = split.frame(window.start, ("robot_obs", "scene_obs"))
    actions = [split.frame(i, (key,))[key] for i in range(window.start, window.end)]
    return replay_actions(world, window.task, first["robot_obs"], first["scene_obs"], actions, mode, slack)


def replay_recording_window(world: DeskWorld, recording, window, mode: str = "relative", slack: int = 30):
    """Replay a window of an in-memory Recording (as sim.demos.play makes them), actions as they would be stored."""
    from sim.dataset import frame_arrays

    key = ACTION_KEYS.get(mode)
    if key is None:
        raise ValueError(f"unknown replay mode {mode!r}; choose one of: {', '.join(ACTION_KEYS)}")
    actions = [frame_arrays(recording.frames, i)[key] for i in range(window.start, window.end)]
    f = recording.frames[window.start]
    return replay_actions(world, window.task, f.robot_obs, f.scene_obs, actions, mode, slack)
