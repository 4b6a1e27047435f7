"""The 34-task oracle: CALVIN's success conditions on a start state and a later state.

Works on any two WorldState snapshots (robot_obs, scene_obs, contacts, block velocities), so it
judges live rollouts and stored data alike. See CALVIN_FACTS.md ("The 34 tasks").
"""

from __future__ import annotations

import numpy as np

from sim import state as S
from sim.scene_spec import COLORS
from sim.tasks import TASKS, check_task
from sim.world import WorldState

BLOCKS = frozenset(f"{c}_block" for c in COLORS)
LIFT_SURFACE = {"table": ("table", 0.05), "slider": ("slider_shelf", 0.03), "drawer": ("drawer", 0.05)}
PLACE_SURFACE = {"place_in_slider": "slider_shelf", "place_in_drawer": "drawer"}


def _pose(state: WorldState, color: str) -> np.ndarray:
    return state.scene_obs[S.block_slice(color)]


def rotation_matrix(euler: np.ndarray) -> np.ndarray:
    """Rotation matrix of extrinsic x-y-z Euler angles (PyBullet's convention): Rz @ Ry @ Rx."""
    (cx, cy, cz), (sx, sy, sz) = np.cos(euler), np.sin(euler)
    return np.array([[cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
                     [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
                     [-sy, cy * sx, cy * cx]])


def _relative_rotation_deg(start_euler: np.ndarray, end_euler: np.ndarray) -> np.ndarray:
    """Extrinsic xyz Euler angles (degrees) of end * start^-1, as CALVIN computes with scipy."""
    r = rotation_matrix(end_euler) @ rotation_matrix(start_euler).T
    pitch = -np.arcsin(np.clip(r[2, 0], -1.0, 1.0))
    roll = np.arctan2(r[2, 1], r[2, 2])
    yaw = np.arctan2(r[1, 0], r[0, 0])
    return np.degrees([roll, pitch, yaw])


def _non_robot(contacts: frozenset[str]) -> frozenset[str]:
    return contacts - {"robot"}


def rotated(start: WorldState, end: WorldState, color: str, direction: str) -> bool:
    a, b = _pose(start, color), _pose(end, color)
    x, y, z = _relative_rotation_deg(a[3:], b[3:])
    turned = 60 < z < 180 if direction == "left" else -180 < z < -60
    return bool(turned and abs(x) < 30 and abs(y) < 30 and np.linalg.norm(b[:3] - a[:3]) <= 0.1
                and _non_robot(end.contacts[color]))


def pushed(start: WorldState, end: WorldState, color: str, direction: str) -> bool:
    dx = _pose(end, color)[0] - _pose(start, color)[0]
    moved = dx > 0.1 if direction == "right" else dx < -0.1
    s, e = _non_robot(start.contacts[color]), _non_robot(end.contacts[color])
    return bool(moved and s and e and s <= e)


def lifted(start: WorldState, end: WorldState, color: str, where: str) -> bool:
    surface, height = LIFT_SURFACE[where]
    dz = _pose(end, color)[2] - _pose(start, color)[2]
    return bool(dz > height and end.contacts[color] == {"robot"} and surface in start.contacts[color])


def placed(start: WorldState, end: WorldState, surface: str) -> bool:
    held = [c for c in COLORS if start.contacts[c] == {"robot"}]
    if len(held) != 1:
        return False
    c = held[0]
    return "robot" not in end.contacts[c] and surface in end.contacts[c]


def pushed_into_drawer(start: WorldState, end: WorldState) -> bool:
    return any(start.contacts[c] == {"table"} and "drawer" in end.contacts[c] and "robot" not in end.contacts[c]
               for c in COLORS)


def stacked(start: WorldState, end: WorldState) -> bool:
    for c in COLORS:
        e = end.contacts[c]
        if not (start.contacts[c] & BLOCKS) and e and e <= BLOCKS and np.all(np.abs(end.block_velocity[c]) < 1):
            return True
    return False


def unstacked(start: WorldState, end: WorldState) -> bool:
    return any(start.contacts[c] and start.contacts[c] <= BLOCKS and not (end.contacts[c] & BLOCKS) for c in COLORS)


def _switched(start: WorldState, end: WorldState, index: int, on: bool) -> bool:
    a, b = start.scene_obs[index] > 0.5, end.scene_obs[index] > 0.5
    return (not a and b) if on else (a and not b)


def is_success(task: str, start: WorldState, end: WorldState) -> bool:
    """Whether ``task`` counts as done at ``end`` for a subtask that began at ``start``."""
    check_task(task)
    parts = task.split("_")
    if task.startswith("rotate_"):
        return rotated(start, end, parts[1], parts[3])
    if task == "push_into_drawer":
        return pushed_into_drawer(start, end)
    if task.startswith("push_"):
        return pushed(start, end, parts[1], parts[3])
    if task.startswith("lift_"):
        return lifted(start, end, parts[1], parts[3])
    if task in PLACE_SURFACE:
        return placed(start, end, PLACE_SURFACE[task])
    joint_delta = {"move_slider_left": (S.SLIDER, 0.15), "move_slider_right": (S.SLIDER, -0.15),
                   "open_drawer": (S.DRAWER, 0.12), "close_drawer": (S.DRAWER, -0.12)}
    if task in joint_delta:
        index, delta = joint_delta[task]
        d = end.scene_obs[index] - start.scene_obs[index]
        return bool(d > delta if delta > 0 else d < delta)
    if task == "stack_block":
        return stacked(start, end)
    if task == "unstack_block":
        return unstacked(start, end)
    lights = {"turn_on_lightbulb": (S.LIGHTBULB, True), "turn_off_lightbulb": (S.LIGHTBULB, False),
              "turn_on_led": (S.LED, True), "turn_off_led": (S.LED, False)}
    index, on = lights[task]
    return _switched(start, end, index, on)


def completed_tasks(start: WorldState, end: WorldState) -> list[str]:
    """Every one of the 34 tasks whose condition holds between ``start`` and ``end``."""
    return [t for t in TASKS if is_success(t, start, end)]
