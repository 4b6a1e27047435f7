"""Replay a recorded window's actions from its recorded first frame and ask the oracle again."""

from __future__ import annotations

import numpy as np

from sim import oracle
from sim.dataset import CalvinSplit
from sim.world import DeskWorld, PhysicsBlowUp

ACTION_KEYS = {"relative": "rel_actions", "absolute": "actions"}


def replay_window(world: DeskWorld, split: CalvinSplit, window, mode: str = "relative", slack: int = 30) -> tuple[bool, int | None]:
    """(success, step of first success) for ``window`` replayed with its recorded actions.

    The world is reset to the window's first frame; after the recorded actions run out, the last
    one (gripper held, no motion in relative mode) is repeated for ``slack`` more steps.
    """
    if mode not in ACTION_KEYS:
        raise ValueError(f"unknown replay mode {mode!r}; choose one of: {', '.join(ACTION_KEYS)}")
    key = ACTION_KEYS[mode]
    first = split.frame(window.start, ("robot_obs", "scene_obs"))
    world.set_state(first["robot_obs"], first["scene_obs"])
    start = world.snapshot()
    actions = [split.frame(i, (key,))[key] for i in range(window.start, window.end)]
    hold = actions[-1].copy() if actions else np.array([0, 0, 0, 0, 0, 0, 1.0])
    if mode == "relative":
        hold[:6] = 0.0
    for t, a in enumerate(actions + [hold] * slack):
        try:
            world.step(np.clip(a, -1, 1) if mode == "relative" else a, mode)
        except PhysicsBlowUp:
            return False, None
        if oracle.is_success(window.task, start, world.snapshot()):
            return True, t + 1
    return False, None
