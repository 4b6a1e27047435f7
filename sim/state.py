"""CALVIN's observation vectors: robot_obs (15) and scene_obs (24), their layout and validation."""

from __future__ import annotations

import numpy as np

from sim.scene_spec import COLORS

ROBOT_OBS_DIM = 15
SCENE_OBS_DIM = 24
ROBOT_OBS_FIELDS = ("tcp_x", "tcp_y", "tcp_z", "tcp_roll", "tcp_pitch", "tcp_yaw", "gripper_width",
                    *(f"joint_{i}" for i in range(1, 8)), "gripper_action")
SCENE_OBS_FIELDS = ("slider", "drawer", "button", "switch", "lightbulb", "led",
                    *(f"{c}_block_{k}" for c in COLORS for k in ("x", "y", "z", "roll", "pitch", "yaw")))
assert len(ROBOT_OBS_FIELDS) == ROBOT_OBS_DIM and len(SCENE_OBS_FIELDS) == SCENE_OBS_DIM

# robot_obs slices
TCP_POS = slice(0, 3)
TCP_EULER = slice(3, 6)
GRIPPER_WIDTH = 6
ARM_JOINTS = slice(7, 14)
GRIPPER_ACTION = 14

# scene_obs indices
SLIDER, DRAWER, BUTTON, SWITCH, LIGHTBULB, LED = range(6)


def block_slice(color: str) -> slice:
    """Slice of scene_obs holding the pose (x, y, z, euler xyz) of the block of ``color``."""
    if color not in COLORS:
        raise ValueError(f"unknown block colour {color!r}; choose one of: {', '.join(COLORS)}")
    start = 6 + 6 * COLORS.index(color)
    return slice(start, start + 6)


def check_vector(name: str, value, dim: int) -> np.ndarray:
    """Return ``value`` as a float64 vector of length ``dim`` or raise a ValueError that says why."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be {dim} numbers, got {value!r}") from e
    if arr.shape != (dim,):
        raise ValueError(f"{name} must have shape ({dim},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = [i for i in range(dim) if not np.isfinite(arr[i])]
        raise ValueError(f"{name} has non-finite values at indices {bad}")
    return arr
