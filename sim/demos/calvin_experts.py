"""Scripted experts for calvin_env's four scenes: waypoint plans over CALVIN's own table geometry.

The same shape as sim.demos.experts (and its Executor runs them): a plan is a list of Waypoints of
absolute TCP targets with the gripper pointing down, or None when the task cannot be done from
this state. Where things are comes from ``world.geometry`` (sim.demos.calvin_world.CalvinGeometry:
probed in calvin_env's loaded meshes), never from numbers copied out of CALVIN's files, so the
experts follow each scene's layout: the drawer, door, button and switch move between A, B, C and D.

How each kind of task is done:
- drawer: the closed fingers go down into the gap behind the drawer's bar and pull (open), or in
  front of the bar and push (close);
- sliding door: the open fingers close around the door's knob, carry it sideways and let go;
- LED: the closed fingers press the button down past its trigger point;
- light bulb: the closed fingertips push the switch's bar up its rails (on) from below, or down
  (off) from above;
- blocks: grasped across a short side (CALVIN's blocks are 4 cm thick and 4, 5.6 or 8 cm long),
  lifted, set down in a free shelf compartment, in the drawer or on another block, turned in the air
  and set down again, or pushed along x or off the table's front edge into the open drawer.
"""

from __future__ import annotations

import sys

import numpy as np

from sim import state as S
from sim.calvin import COLORS
from sim.demos.calvin_world import hand_band
from sim.demos.experts import CLOSE, OPEN, Executor, StepLimit, Style, Waypoint, corridor_free, dispatch  # noqa: F401 - re-exported

TRAVEL_Z = 0.62  # above the table's parts the hand passes over (not the back wall, the lamp or the LED)
NEUTRAL_YAW = np.pi / 2  # CALVIN's robot starts with the fingers closing along x
BLOCKS = frozenset(f"{c}_block" for c in COLORS)
SLIDER_MOVE, DRAWER_MOVE = 0.15, 0.12  # what CALVIN's oracle asks of the door and the drawer
REACH = 0.9  # m from the Panda's shoulder: its reach with the hand pointing down
PUSH_HEIGHT = 0.02  # m above the table: the fingertips just clear it and meet a block's middle
FINGER_GAP = 0.075  # m: how wide a block the open fingers take with room to spare


def wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def _nearest(candidates, current: float) -> list[float]:
    return sorted((wrap(c) for c in candidates), key=lambda g: abs(wrap(g - current)))


def tcp_yaw(world) -> float:
    return float(world.robot_obs()[S.TCP_EULER][2])


def _up(world, gripper: float, z: float = TRAVEL_Z) -> Waypoint:
    tcp = world.robot_obs()[S.TCP_POS]
    return Waypoint(np.array([tcp[0], tcp[1], max(z, tcp[2])]), tcp_yaw(world), gripper)


def _across_x(world) -> float:
    """The yaw nearest the hand's that closes the fingers along world x."""
    return _nearest([np.pi / 2, -np.pi / 2], tcp_yaw(world))[0]


# ---------------------------------------------------------------- blocks
def block_pose(world, color: str) -> tuple[np.ndarray, float]:
    pose = world.scene_obs()[S.block_slice(color)]
    return pose[:3].copy(), float(pose[5])


def block_size(world, color: str) -> np.ndarray:
    return world.block_size(color)


def held_block(state) -> str | None:
    held = [c for c in COLORS if state.contacts[c] == {"robot"}]
    return held[0] if len(held) == 1 else None


def grasp_yaws(world, color: str) -> list[float]:
    """TCP yaws that close the fingers across a side the open hand can take, nearest the neutral yaw first."""
    _, yaw = block_pose(world, color)
    lx, ly, _ = block_size(world, color)
    # at TCP yaw = block yaw the fingers close along the block's own y
    cands = []
    if ly <= FINGER_GAP:
        cands += [yaw, yaw + np.pi]
    if lx <= FINGER_GAP:
        cands += [yaw + np.pi / 2, yaw - np.pi / 2]
    return _nearest(cands, NEUTRAL_YAW)


def _grasp(world, pos: np.ndarray, g: float, z: float) -> list[Waypoint]:
    x, y = pos[0], pos[1]
    return [_up(world, OPEN), Waypoint(np.array([x, y, TRAVEL_Z]), g, OPEN),
            Waypoint(np.array([x, y, z + 0.05]), g, OPEN),
            Waypoint(np.array([x, y, z]), g, OPEN, speed=0.5),
            Waypoint(np.array([x, y, z]), g, CLOSE, wait=8)]


def _grasp_z(world, color: str) -> float:
    pos, _ = block_pose(world, color)
    return float(pos[2] + 0.002)


def _others_clear(world, state, color: str, xy: np.ndarray, radius: float = 0.075) -> bool:
    """No other block's centre within ``radius`` of ``xy`` (the open hand's reach around a target)."""
    for c in COLORS:
        if c != color and np.hypot(*(state.scene_obs[S.block_slice(c)][:2] - xy)) < radius:
            return False
    return True


def _under_door(world, state, x: float, half: float = 0.0) -> bool:
    lo, hi = world.geometry.door_span(state.scene_obs[S.SLIDER])
    return lo - half - 0.01 < x < hi + half + 0.01


def _clear_grasp(world, color: str, pos: np.ndarray, z: float) -> float | None:
    """The first grasp yaw (nearest the neutral one) at which the open hand fits around the block, down to ``z``."""
    for g in grasp_yaws(world, color):
        if all(world.hand_clear([pos[0], pos[1], zz], g, ignore=(color,)) for zz in (z, z + 0.05)):
            return g
    return None


def plan_lift(world, rng, color: str, where: str) -> list[Waypoint] | None:
    state = world.snapshot()
    surface = {"table": "table", "slider": "slider_shelf", "drawer": "drawer"}[where]
    if held_block(state) is not None or state.contacts[color] != {surface}:
        return None
    if where == "drawer" and state.scene_obs[S.DRAWER] < 0.15:
        return None
    pos, _ = block_pose(world, color)
    z = _grasp_z(world, color)
    g = _clear_grasp(world, color, pos, z)
    if g is None:
        return None
    rise = rng.uniform(0.08, 0.12)
    return _grasp(world, pos, g, z) + [Waypoint(np.array([pos[0], pos[1], z + rise]), g, CLOSE, speed=0.7, wait=2)]


def _held_offset(world, color: str) -> float:
    return float(world.robot_obs()[2] - block_pose(world, color)[0][2])


def _release_z(world, color: str, target: np.ndarray) -> float:
    return float(target[2] + _held_offset(world, color) + 0.006)


def _release_clear(world, color: str, target: np.ndarray, yaw: float, ignore: tuple[str, ...] = ()) -> bool:
    z = _release_z(world, color, target)
    return all(world.hand_clear([target[0], target[1], zz], yaw, ignore=(color, *ignore)) for zz in (z, z + 0.04))


def _release(world, color: str, target: np.ndarray, yaw: float) -> list[Waypoint]:
    """Carry the held block over ``target`` (its centre's place) and set it down there."""
    z = _release_z(world, color, target)
    return [_up(world, CLOSE), Waypoint(np.array([target[0], target[1], TRAVEL_Z]), yaw, CLOSE),
            Waypoint(np.array([target[0], target[1], z + 0.04]), yaw, CLOSE),
            Waypoint(np.array([target[0], target[1], z]), yaw, CLOSE, speed=0.4, wait=2),
            Waypoint(np.array([target[0], target[1], z]), yaw, OPEN, wait=8),
            Waypoint(np.array([target[0], target[1], TRAVEL_Z]), yaw, OPEN)]


def _free_compartments(world, state, color: str) -> list[tuple[float, float, float, float]]:
    """(x0, x1, y0, y1) of the shelf compartments the door does not cover and no other block takes."""
    g = world.geometry
    out = []
    for side in ("slider_left", "slider_right"):
        box = g.surfaces[side]
        cx = float(box.centre[0])
        if _under_door(world, state, cx, 0.03):
            continue
        if any("slider_shelf" in state.contacts[c] and abs(state.scene_obs[S.block_slice(c)][0] - cx) < 0.1
               for c in COLORS if c != color):
            continue
        out.append((float(box.lo[0]), float(box.hi[0]), float(box.lo[1]), float(box.hi[1])))
    return out


def plan_place(world, rng, where: str) -> list[Waypoint] | None:
    state = world.snapshot()
    color = held_block(state)
    if color is None:
        return None
    g = world.geometry
    half = block_size(world, color)[2] / 2
    yaw = tcp_yaw(world)
    if where == "slider":
        yaw = _across_x(world)  # the hand's long side along the shelf: nothing else fits by the back wall
        free = _free_compartments(world, state, color)
        if not free:
            return None
        for _ in range(12):
            x0, x1, y0, y1 = free[rng.integers(len(free))]
            lo, hi = hand_band(g, state.scene_obs[S.SLIDER], x0 + 0.02, x1 - 0.02)
            if lo > hi:
                continue
            target = np.array([rng.uniform(lo, hi), 0.5 * (y0 + y1), g.shelf_z + half])
            if _release_clear(world, color, target, yaw):
                return _release(world, color, target, yaw)
        return None
    q = state.scene_obs[S.DRAWER]
    if q < 0.15:
        return None
    inside = g.drawer_inside(q)
    for _ in range(12):
        target = np.array([rng.uniform(inside.lo[0] + 0.04, inside.hi[0] - 0.04),
                           rng.uniform(inside.lo[1] + 0.01, inside.hi[1] - 0.01), g.drawer_floor_z + half])
        if _others_clear(world, state, color, target[:2], 0.08) and _release_clear(world, color, target, yaw):
            return _release(world, color, target, yaw)
    return None


def plan_stack(world, rng) -> list[Waypoint] | None:
    state = world.snapshot()
    color = held_block(state)
    if color is None:
        return None
    bases = [c for c in COLORS if c != color and state.contacts[c] == {"table"}]
    yaw = tcp_yaw(world)
    for base in rng.permutation(bases) if bases else []:
        base = str(base)
        pos, _ = block_pose(world, base)
        top = pos[2] + block_size(world, base)[2] / 2 + block_size(world, color)[2] / 2
        target = np.array([pos[0], pos[1], top])
        if _release_clear(world, color, target, yaw, ignore=(base,)):
            return _release(world, color, target, yaw)
    return None


def plan_unstack(world, rng) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None:
        return None
    tops = [c for c in COLORS if state.contacts[c] and state.contacts[c] <= BLOCKS]
    if not tops:
        return None
    color = tops[0]
    pos, _ = block_pose(world, color)
    z = _grasp_z(world, color)
    g = _clear_grasp(world, color, pos, z)
    if g is None:
        return None
    return _grasp(world, pos, g, z) + [
        Waypoint(np.array([pos[0], pos[1], z + rng.uniform(0.08, 0.11)]), g, CLOSE, speed=0.6, wait=2)]


def plan_rotate(world, rng, color: str, direction: str) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None or state.contacts[color] != {"table"}:
        return None
    pos, _ = block_pose(world, color)
    sign = 1.0 if direction == "left" else -1.0
    z = _grasp_z(world, color)
    for g in grasp_yaws(world, color):
        if not all(world.hand_clear([pos[0], pos[1], zz], g, ignore=(color,)) for zz in (z, z + 0.05)):
            continue
        for turn in rng.permutation(np.deg2rad([80, 90, 100, 110])):
            end = g + sign * turn
            if abs(wrap(end - NEUTRAL_YAW)) > np.deg2rad(150):  # the wrist's comfortable range
                continue
            if not world.hand_clear([pos[0], pos[1], z + 0.004], float(end), ignore=(color,)):
                continue
            lift = z + 0.06
            return _grasp(world, pos, g, z) + [
                Waypoint(np.array([pos[0], pos[1], lift]), g, CLOSE, speed=0.7),
                Waypoint(np.array([pos[0], pos[1], lift]), float(end), CLOSE),
                Waypoint(np.array([pos[0], pos[1], z + 0.004]), float(end), CLOSE, speed=0.5, wait=2),
                Waypoint(np.array([pos[0], pos[1], z + 0.004]), float(end), OPEN, wait=8),
                Waypoint(np.array([pos[0], pos[1], TRAVEL_Z]), float(end), OPEN)]
    return None


def _corridor_free(world, state, color: str, start: np.ndarray, end: np.ndarray, width: float = 0.07) -> bool:
    return corridor_free(state, color, start, end, world.geometry.button.centre[:2], width)


def _half_extent(world, color: str, axis: int) -> float:
    """Half the block's extent along world x (axis 0) or y (axis 1) at its yaw."""
    lx, ly, _ = block_size(world, color)
    _, yaw = block_pose(world, color)
    c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
    return 0.5 * (lx * c + ly * s) if axis == 0 else 0.5 * (lx * s + ly * c)


def plan_push(world, rng, color: str, direction: str) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None or state.contacts[color] != {"table"}:
        return None
    g = world.geometry
    pos, _ = block_pose(world, color)
    s = 1.0 if direction == "right" else -1.0
    tb = g.surfaces["table"]
    dist = rng.uniform(0.14, 0.17)
    block_end = pos[0] + s * dist
    if not (tb.lo[0] - 0.05 < block_end < tb.hi[0] + 0.05):
        return None
    if not _corridor_free(world, state, color, pos, np.array([block_end, pos[1]])):
        return None
    z = g.table_z + PUSH_HEIGHT
    start = np.array([pos[0] - s * (_half_extent(world, color, 0) + 0.025), pos[1], z])
    end = np.array([start[0] + s * (dist + 0.02), pos[1], z])
    # the closed fingers' wide face (6 cm, along their closing axis) toward the block: they close along y
    yaw = _nearest([0.0, np.pi], tcp_yaw(world))[0]
    if not all(world.hand_clear(p_, yaw, open_=False, ignore=(color,)) for p_ in (start, end)):
        return None
    return [_up(world, CLOSE), Waypoint(np.array([start[0], start[1], TRAVEL_Z]), yaw, CLOSE),
            Waypoint(start, yaw, CLOSE, speed=0.6),
            Waypoint(end, yaw, CLOSE, speed=0.5),
            Waypoint(np.array([end[0], end[1], TRAVEL_Z]), yaw, CLOSE)]


def plan_push_into_drawer(world, rng) -> list[Waypoint] | None:
    state = world.snapshot()
    q = state.scene_obs[S.DRAWER]
    if held_block(state) is not None or q < 0.15:
        return None
    g = world.geometry
    inside = g.drawer_inside(q)
    for color in rng.permutation(COLORS):
        color = str(color)
        pos, _ = block_pose(world, color)
        if state.contacts[color] != {"table"} or not (inside.lo[0] + 0.03 < pos[0] < inside.hi[0] - 0.03):
            continue
        half_y = _half_extent(world, color, 1)
        z = g.table_z + PUSH_HEIGHT
        start = np.array([pos[0], pos[1] + half_y + 0.025, z])
        end = np.array([pos[0], g.table_front_y() - half_y - rng.uniform(0.02, 0.04), z])
        if not _corridor_free(world, state, color, pos, np.array([pos[0], g.table_front_y()])):
            continue
        if start[1] > g.surfaces["table"].hi[1] + 0.06:
            continue
        yaw = _across_x(world)
        return [_up(world, CLOSE), Waypoint(np.array([start[0], start[1], TRAVEL_Z]), yaw, CLOSE),
                Waypoint(start, yaw, CLOSE, speed=0.6),
                Waypoint(end, yaw, CLOSE, speed=0.6),
                Waypoint(np.array([end[0], end[1] + 0.03, TRAVEL_Z]), yaw, CLOSE)]
    return None


# ---------------------------------------------------------------- the table's parts
def plan_slider(world, rng, direction: str) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None:
        return None
    g = world.geometry
    q = state.scene_obs[S.SLIDER]
    lo, hi = g.limits["slider"]
    room = (hi - q) if direction == "left" else (q - lo)
    d = min(rng.uniform(0.18, 0.22), room - 0.004)
    if d < SLIDER_MOVE + 0.01:
        return None
    knob = g.door_knob(q)
    pos = np.array([knob.centre[0], knob.centre[1] + 0.004, knob.centre[2]])
    step = g.axes["slider"] * (d if direction == "left" else -d)
    yaw = _across_x(world)
    return [_up(world, OPEN), Waypoint(np.array([pos[0], pos[1], TRAVEL_Z]), yaw, OPEN),
            Waypoint(pos + [0, 0, 0.04], yaw, OPEN),
            Waypoint(pos, yaw, OPEN, speed=0.5),
            Waypoint(pos, yaw, CLOSE, wait=8),
            Waypoint(pos + step, yaw, CLOSE, speed=0.6),
            Waypoint(pos + step, yaw, OPEN, wait=6),
            Waypoint(np.array([pos[0] + step[0], pos[1] - 0.03, TRAVEL_Z]), yaw, OPEN)]


def plan_drawer(world, rng, action: str) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None:
        return None
    g = world.geometry
    q = state.scene_obs[S.DRAWER]
    lo, hi = g.limits["drawer"]
    bar = g.drawer_bar(q)
    x = bar.centre[0] + rng.uniform(-0.05, 0.05)
    z = bar.lo[2] + 0.012
    yaw = _across_x(world)
    axis = g.axes["drawer"]
    if action == "open":
        d = min(rng.uniform(0.16, 0.2), hi - q - 0.003)
        if d < DRAWER_MOVE + 0.015:
            return None
        gap_y = (bar.hi[1] + g.drawer_front_y + axis[1] * q) / 2
        hook = np.array([x, gap_y, z])
        return [_up(world, CLOSE), Waypoint(np.array([x, gap_y, 0.52]), yaw, CLOSE),
                Waypoint(hook, yaw, CLOSE, speed=0.5),
                Waypoint(hook + axis * d, yaw, CLOSE, speed=0.5),
                Waypoint(hook + axis * d + [0, -0.02, 0.16], yaw, CLOSE)]
    d = min(q - lo - rng.uniform(0.0, 0.01), q)
    if d < DRAWER_MOVE + 0.015:
        return None
    front = np.array([x, bar.lo[1] - 0.025, z])
    return [_up(world, CLOSE), Waypoint(np.array([x, front[1], 0.52]), yaw, CLOSE),
            Waypoint(front, yaw, CLOSE, speed=0.5),
            Waypoint(front - axis * (d + 0.01), yaw, CLOSE, speed=0.5),
            Waypoint(front - axis * (d - 0.03) + [0, 0, 0.16], yaw, CLOSE)]


def plan_button(world, rng, want_on: bool) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None or (state.scene_obs[S.LED] > 0.5) == want_on:
        return None
    g = world.geometry
    top = np.array([*g.button.centre[:2], g.button_top])
    yaw = _across_x(world)
    press = top - [0, 0, rng.uniform(0.016, 0.02)]
    return [_up(world, CLOSE), Waypoint(top + [0, 0, 0.1], yaw, CLOSE),
            Waypoint(top + [0, 0, 0.02], yaw, CLOSE, speed=0.6),
            Waypoint(press, yaw, CLOSE, speed=0.4, wait=3),
            Waypoint(top + [0, 0, 0.1], yaw, CLOSE, speed=0.6)]


def plan_switch(world, rng, want_on: bool) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None or (state.scene_obs[S.LIGHTBULB] > 0.5) == want_on:
        return None
    g = world.geometry
    q = state.scene_obs[S.SWITCH]
    lo, hi = g.limits["switch"]
    axis = g.axes["switch"]
    bar = g.moved(g.switch_bar, "switch", q)
    top = g.moved(g.switch, "switch", q).hi[2] - 0.004  # the bar's top (its box's, less pybullet's margin)
    travel = min(rng.uniform(0.065, 0.08), (hi - q - 0.002) if want_on else (q - lo - 0.002))
    if travel < 0.05:
        return None
    x = bar.centre[0] + rng.uniform(-0.03, 0.03)
    y = bar.lo[1] + 0.01
    yaw = _across_x(world)
    if want_on:  # fingertips under the bar, then up its rails
        start = np.array([x, y, bar.lo[2] - 0.015])
        end = start + axis * (travel + 0.025)
    else:  # fingertips on the bar, then down; the raised bar is at the arm's reach: the hand tilts back
        start = np.array([x, y + 0.005, top + 0.012])
        end = start - axis * (travel + 0.012)
        tilt = (np.pi - 0.5, -0.3 if x > 0 else 0.3)
        return [_up(world, CLOSE), Waypoint(np.array([x, y - 0.06, start[2] + 0.04]), yaw, CLOSE, tilt=tilt),
                Waypoint(start, yaw, CLOSE, speed=0.5, tilt=tilt),
                Waypoint(end, yaw, CLOSE, speed=0.4, tilt=tilt),
                Waypoint(end + [0, -0.08, 0.04], yaw, CLOSE, tilt=tilt),
                Waypoint(end + [0, -0.1, 0.06], yaw, CLOSE)]
    return [_up(world, CLOSE), Waypoint(np.array([x, y - 0.06, max(start[2] + 0.08, TRAVEL_Z)]), yaw, CLOSE),
            Waypoint(np.array([x, y - 0.06, start[2]]), yaw, CLOSE),
            Waypoint(start, yaw, CLOSE, speed=0.5),
            Waypoint(end, yaw, CLOSE, speed=0.4),
            Waypoint(end + [0, -0.08, 0.0], yaw, CLOSE)]


# ---------------------------------------------------------------- the planner interface
SHELF_DEPTH = 0.07  # m: a block held across x must be no longer than this along y to stand in a compartment


def lead_in_lifts(focus: str, lifts: list[str], world) -> list[str]:
    """The lifts that may lead into ``focus``: a place in the shelf needs a block that fits it as the
    hand holds it (8 cm blocks do not: held across their 4 cm side they stand 8 cm deep)."""
    if focus != "place_in_slider":
        return lifts
    return [t for t in lifts if block_size(world, t.split("_")[1])[0] <= SHELF_DEPTH]


def start_ok(focus: str, world, state) -> bool:
    """Whether a start state leaves room for a holding task's end (checked before its lead-in)."""
    if focus == "place_in_drawer":
        return state.scene_obs[S.DRAWER] >= 0.15 and not any("drawer" in state.contacts[c] for c in COLORS)
    if focus == "place_in_slider":
        return bool(_free_compartments(world, state, "")) and any(
            block_size(world, c)[0] <= SHELF_DEPTH and state.contacts[c] == {"table"} for c in COLORS)
    return True


def plan_reachable(world, plan: list[Waypoint]) -> bool:
    """Every waypoint within the arm's reach (CALVIN's IK settles wherever it can; the plan is judged by its run)."""
    shoulder = np.asarray(world.e.robot.base_position, float) + [0.0, 0.0, 0.333]
    return all(np.linalg.norm(np.asarray(wp.pos) - shoulder) < REACH for wp in plan)


def plan(task: str, world, rng: np.random.Generator) -> list[Waypoint] | None:
    """The expert's waypoints for ``task`` from the world's current state, or None if infeasible."""
    return dispatch(task, world, rng, sys.modules[__name__])
