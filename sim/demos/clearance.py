"""Will the Panda hand fit? A conservative check of the hand's volume against the desk's parts.

The scripted experts use it to pick grasp yaws and to skip tasks the hand cannot do from the
current state (a block too near the sliding door to be grasped across y, say). Boxes are
axis-aligned (x, y, z ranges) in the world frame; the hand is an oriented box around the TCP.
"""

from __future__ import annotations

import numpy as np

from sim import state as S
from sim.desk import (CABINET_Y, DRAWER_HANDLE_Y, SHELF_TOP_Z, SHELF_Y, SLIDER_HANDLE, SWITCH_AXIS, SWITCH_KNOB,
                      SWITCH_ROD, TABLE_TOP_Z)
from sim.scene_spec import COLORS

HAND_HALF_ALONG = 0.105  # half the hand's length along the finger axis
HAND_HALF_ACROSS = 0.035
HAND_BOTTOM = 0.04  # the palm starts this far above the TCP
HAND_TOP = 0.14  # hand and wrist
FINGERS_HALF_ALONG = 0.055  # open fingers reach this far along the finger axis
FINGERS_HALF_ACROSS = 0.012

Box = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]


def desk_boxes(world, scene_obs: np.ndarray) -> list[Box]:
    """Bounding boxes of the desk parts the hand could hit, at the joint values in ``scene_obs``."""
    sc = world.scene
    q_slider, q_drawer, q_button, q_switch = (scene_obs[S.SLIDER], scene_obs[S.DRAWER], scene_obs[S.BUTTON],
                                              scene_obs[S.SWITCH])
    door_x = sc.slider_x + 0.17 - q_slider
    handle_x = sc.slider_x + SLIDER_HANDLE[0] - q_slider
    knob = np.array([sc.switch_x, *SWITCH_KNOB]) + q_switch * np.array(SWITCH_AXIS)
    y0 = CABINET_Y
    boxes: list[Box] = [
        ((door_x - 0.15, door_x + 0.15), (y0 - 0.03, y0 - 0.02), (0.46, 0.58)),  # sliding door
        ((handle_x - 0.01, handle_x + 0.01), (y0 - 0.06, y0 - 0.03), (0.487, 0.577)),  # its handle
        ((-0.5, 0.5), (0.11 + y0, 0.14 + y0), (TABLE_TOP_Z, 0.70)),  # back wall
        ((sc.switch_x - 0.05, sc.switch_x + 0.05), (SHELF_Y - 0.06, SHELF_Y + 0.06), (TABLE_TOP_Z, 0.58)),  # housing
        ((sc.switch_x - 0.035, sc.switch_x + 0.035), (SHELF_Y - 0.035, SHELF_Y + 0.035), (0.58, 0.65)),  # bulb
        ((knob[0] - 0.012, knob[0] + 0.012), (knob[1] - 0.012, knob[1] + 0.012 + SWITCH_ROD),
         (knob[2] - 0.012, knob[2] + 0.012)),  # switch knob and its rod
        ((sc.button_x - 0.03, sc.button_x + 0.03), (-0.15, -0.09), (TABLE_TOP_Z, 0.47 - q_button)),  # button
        ((sc.button_x - 0.016, sc.button_x + 0.016), (0.118 + y0, 0.15 + y0), (0.614, 0.646)),  # LED
        ((-0.5, 0.5), (-0.24, 0.17), (0.40, TABLE_TOP_Z)),  # table top
    ]
    for wx in (-0.29, 0.015, 0.32):  # shelf walls and divider
        boxes.append(((sc.slider_x + wx - 0.005, sc.slider_x + wx + 0.005), (SHELF_Y - 0.06, SHELF_Y + 0.06),
                      (SHELF_TOP_Z, SHELF_TOP_Z + 0.06)))
    dx, dy = sc.drawer_x, -q_drawer
    boxes += [
        ((dx - 0.165, dx + 0.165), (-0.26 + dy, -0.24 + dy), (0.27, 0.40)),  # drawer front panel
        ((dx - 0.06, dx + 0.06), (DRAWER_HANDLE_Y - 0.008 + dy, -0.25 + dy), (0.32, 0.34)),  # handle
        ((dx - 0.15, dx - 0.14), (-0.235 + dy, 0.075 + dy), (0.29, 0.34)),  # drawer walls
        ((dx + 0.14, dx + 0.15), (-0.235 + dy, 0.075 + dy), (0.29, 0.34)),
    ]
    return boxes


def block_boxes(world, scene_obs: np.ndarray, ignore=(), margin: float = 0.01) -> list[Box]:
    out = []
    for c in COLORS:
        if c in ignore:
            continue
        x, y, z, _, _, yaw = scene_obs[S.block_slice(c)]
        lx, ly, lz = world.scene.block_extent(c)
        hx = 0.5 * (lx * abs(np.cos(yaw)) + ly * abs(np.sin(yaw))) + margin
        hy = 0.5 * (lx * abs(np.sin(yaw)) + ly * abs(np.cos(yaw))) + margin
        out.append(((x - hx, x + hx), (y - hy, y + hy), (z - lz / 2, z + lz / 2 + margin)))
    return out


def _rect_hits_box(cx: float, cy: float, yaw: float, half_along: float, half_across: float, box: Box) -> bool:
    """Separating-axis test of the oriented rectangle against the box's x-y footprint."""
    u = np.array([np.sin(yaw), -np.cos(yaw)])  # finger axis
    v = np.array([np.cos(yaw), np.sin(yaw)])
    c = np.array([cx, cy])
    corners = np.array([c + su * half_along * u + sv * half_across * v for su in (-1, 1) for sv in (-1, 1)])
    (x0, x1), (y0, y1), _ = box
    if corners[:, 0].max() < x0 or corners[:, 0].min() > x1 or corners[:, 1].max() < y0 or corners[:, 1].min() > y1:
        return False
    box_corners = np.array([[x, y] for x in (x0, x1) for y in (y0, y1)])
    for axis, half in ((u, half_along), (v, half_across)):
        proj = (box_corners - c) @ axis
        if proj.max() < -half or proj.min() > half:
            return False
    return True


def hand_clear(world, x: float, y: float, tcp_z: float, yaw: float, *, ignore=(), block_margin: float = 0.01,
               fingers: bool = True) -> bool:
    """True if the hand (and its open fingers) at TCP (x, y, tcp_z) with ``yaw`` hits no desk part
    and no block other than those in ``ignore``."""
    scene_obs = world.scene_obs()
    parts = [("hand", HAND_HALF_ALONG, HAND_HALF_ACROSS, tcp_z + HAND_BOTTOM, tcp_z + HAND_TOP)]
    if fingers:
        parts.append(("fingers", FINGERS_HALF_ALONG, FINGERS_HALF_ACROSS, tcp_z - 0.005, tcp_z + HAND_BOTTOM))
    for box in desk_boxes(world, scene_obs) + block_boxes(world, scene_obs, ignore, block_margin):
        (_, _), (_, _), (z0, z1) = box
        for _, along, across, lo, hi in parts:
            if hi > z0 and lo < z1 and _rect_hits_box(x, y, yaw, along, across, box):
                return False
    return True
