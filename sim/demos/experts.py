"""Scripted experts for the 34 tasks: waypoint plans run as absolute TCP targets.

An expert looks at the world (privileged state: it is the demonstrator, not the policy), returns a
list of waypoints, or None when the task cannot be done from this state (e.g. no block to lift,
the drawer already open, a grasp the hand cannot fit). ``Executor`` moves the TCP target toward
each waypoint at the episode's speed with a little noise, so demonstrations vary like play data.
All plans keep the gripper pointing down and choose yaws whose hand footprint clears the desk
(``sim.demos.clearance``).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Callable

import numpy as np

from sim import state as S
from sim.demos.clearance import hand_clear
from sim.desk import (
    DRAWER_FLOOR_Z,
    DRAWER_HANDLE_Y,
    DRAWER_HANDLE_Z,
    DRAWER_HOOK_Y,
    SHELF_TOP_Z,
    SHELF_Y,
    SLIDER_HANDLE,
    SWITCH_AXIS,
    SWITCH_KNOB,
    SWITCH_RANGE,
    TABLE_TOP_Z,
    drawer_box,
)
from sim.scene_spec import COLORS
from sim.tasks import check_task

OPEN, CLOSE = 1.0, -1.0
TRAVEL_Z = 0.63  # above everything on the desk but the back wall
SETTLE_STEPS = 3
BLOCKS = frozenset(f"{c}_block" for c in COLORS)


@dataclass
class Waypoint:
    pos: np.ndarray
    yaw: float
    gripper: float
    speed: float = 1.0  # times the episode's base speed
    wait: int = 0  # control steps to hold once there
    tilt: tuple[float, float] = (np.pi, 0.0)  # TCP roll and pitch: pointing down unless a far target needs a tilt


@dataclass(frozen=True)
class Style:
    """Per-demonstration randomisation: how fast and how steadily the expert moves."""

    speed: float  # m per control step
    yaw_speed: float  # rad per control step
    noise: float  # std of the noise on each commanded position (m)

    @staticmethod
    def sample(rng: np.random.Generator) -> "Style":
        return Style(speed=float(rng.uniform(0.009, 0.016)), yaw_speed=float(rng.uniform(0.035, 0.05)),
                     noise=float(rng.uniform(0.0, 0.0015)))


def wrap_to(a: float) -> float:
    """``a`` wrapped into [-pi, pi)."""
    return float((a + np.pi) % (2 * np.pi) - np.pi)


class StepLimit(RuntimeError):
    """The expert ran out of control steps."""


class Executor:
    """Drives the world toward waypoints with absolute actions; ``before_step`` sees every action."""

    def __init__(self, world, style: Style, rng: np.random.Generator,
                 before_step: Callable[[np.ndarray], None] | None = None,
                 after_step: Callable[[], None] | None = None, max_steps: int = 400) -> None:
        self.world, self.style, self.rng = world, style, rng
        self.before_step, self.after_step = before_step, after_step
        self.max_steps = max_steps
        self.steps = 0
        obs = world.robot_obs()
        self.target = obs[S.TCP_POS].copy()
        self.yaw = float(obs[S.TCP_EULER][2])
        self.gripper = 1.0 if obs[S.GRIPPER_ACTION] > 0 else -1.0
        self.tilt = (np.pi, 0.0)

    def act(self, pos: np.ndarray, yaw: float, gripper: float) -> None:
        if self.steps >= self.max_steps:
            raise StepLimit(f"expert used all {self.max_steps} steps")
        noisy = pos + self.rng.normal(0.0, self.style.noise, 3) if self.style.noise > 0 else pos
        action = np.array([*noisy, self.tilt[0], self.tilt[1], yaw, gripper])
        if self.before_step is not None:
            self.before_step(action)
        self.world.step(action, "absolute")
        self.steps += 1
        if self.after_step is not None:
            self.after_step()

    def run(self, plan: list[Waypoint]) -> None:
        for wp in plan:
            goal = np.asarray(wp.pos, dtype=float)
            # the shortest way round to the waypoint's yaw, as an unwrapped angle
            goal_yaw = self.yaw + (wp.yaw - self.yaw + np.pi) % (2 * np.pi) - np.pi
            speed = self.style.speed * wp.speed
            while True:
                d = goal - self.target
                dist = float(np.linalg.norm(d))
                dyaw = goal_yaw - self.yaw
                if dist < 1e-9 and abs(dyaw) < 1e-9 and self.tilt == wp.tilt:
                    break
                self.target = goal.copy() if dist <= speed else self.target + d / dist * speed
                self.yaw += float(np.clip(dyaw, -self.style.yaw_speed, self.style.yaw_speed))
                if self.tilt != wp.tilt:  # turn toward the waypoint's tilt at the yaw speed
                    self.tilt = tuple(b if abs(wrap_to(b - a)) <= self.style.yaw_speed
                                      else float(a + np.sign(wrap_to(b - a)) * self.style.yaw_speed)
                                      for a, b in zip(self.tilt, wp.tilt))
                self.gripper = wp.gripper
                self.act(self.target, self.yaw, wp.gripper)
            self.gripper = wp.gripper
            for _ in range(wp.wait):
                self.act(self.target, self.yaw, wp.gripper)
        # come to rest, so that what follows (the next task's window) starts from a still robot,
        # as a replay from its first frame does
        for _ in range(SETTLE_STEPS):
            self.act(self.target, self.yaw, self.gripper)


# ---------------------------------------------------------------- world facts
def block_pose(world, color: str) -> tuple[np.ndarray, float]:
    pose = world.scene_obs()[S.block_slice(color)]
    return pose[:3].copy(), float(pose[5])


def held_block(state) -> str | None:
    held = [c for c in COLORS if state.contacts[c] == {"robot"}]
    return held[0] if len(held) == 1 else None


def _nearest(candidates: list[float], current: float) -> list[float]:
    return sorted(candidates, key=lambda g: abs((g - current + np.pi) % (2 * np.pi) - np.pi))


def grasp_yaws(world, color: str, current_yaw: float) -> list[float]:
    """TCP yaws that close the fingers across a short side of the block, nearest first."""
    _, yaw = block_pose(world, color)
    cube = world.scene.block_extent(color)[0] < 0.045
    steps = (0, 1, 2, 3) if cube else (0, 2)
    cands = [float((yaw + k * np.pi / 2 + np.pi) % (2 * np.pi) - np.pi) for k in steps]
    return _nearest(cands, current_yaw)


def feasible_grasp(world, color: str, current_yaw: float, tcp_z: float) -> float | None:
    pos, _ = block_pose(world, color)
    for g in grasp_yaws(world, color, current_yaw):
        if hand_clear(world, pos[0], pos[1], tcp_z, g, ignore=(color,)):
            return g
    return None


def _along_x(current_yaw: float) -> list[float]:
    """Yaws that put the finger axis along world x (the hand is then narrow in y)."""
    return _nearest([np.pi / 2, -np.pi / 2], current_yaw)


def travel(pos, yaw, gripper, z: float = TRAVEL_Z) -> list[Waypoint]:
    """Up to travel height, across, and down to ``pos``'s height a little above it."""
    x, y, tz = pos
    return [Waypoint(np.array([x, y, max(z, tz)]), yaw, gripper)]


def _up(world, gripper, z: float = TRAVEL_Z) -> Waypoint:
    tcp = world.robot_obs()[S.TCP_POS]
    return Waypoint(np.array([tcp[0], tcp[1], max(z, tcp[2])]), float(world.robot_obs()[5]), gripper)


# ---------------------------------------------------------------- the experts
def _grasp(world, pos: np.ndarray, z: float, g: float, pre: float = 0.05) -> list[Waypoint]:
    """Up, over the block at travel height, down (slowly at the end) and close the fingers."""
    x, y = pos[0], pos[1]
    return [_up(world, OPEN), Waypoint(np.array([x, y, TRAVEL_Z]), g, OPEN),
            Waypoint(np.array([x, y, z + pre]), g, OPEN),
            Waypoint(np.array([x, y, z]), g, OPEN, speed=0.5),
            Waypoint(np.array([x, y, z]), g, CLOSE, wait=6)]


def plan_lift(world, rng, color: str, where: str) -> list[Waypoint] | None:
    state = world.snapshot()
    surface = {"table": "table", "slider": "slider_shelf", "drawer": "drawer"}[where]
    if held_block(state) is not None or state.contacts[color] != {surface}:
        return None
    if where == "drawer" and state.scene_obs[S.DRAWER] < 0.18:
        return None
    pos, _ = block_pose(world, color)
    z = pos[2] - 0.004
    yaw = float(world.robot_obs()[5])
    g = feasible_grasp(world, color, yaw, z)
    if g is None:
        return None
    rise = rng.uniform(0.08, 0.12)
    return _grasp(world, pos, z, g) + [Waypoint(np.array([pos[0], pos[1], z + rise]), g, CLOSE, speed=0.7, wait=2)]


def _compartment_free(world, side: str, state) -> bool:
    cx = world.scene.slider_compartments()[0 if side == "left" else 1]
    door = world.scene.slider_x + 0.17 - state.scene_obs[S.SLIDER]
    if abs(cx - door) < 0.12:  # behind the door
        return False
    for c in COLORS:
        p = state.scene_obs[S.block_slice(c)]
        if "slider_shelf" in state.contacts[c] and abs(p[0] - cx) < 0.14:
            return False
    return True


def _held_offset(world, color: str) -> float:
    """How far the held block's centre hangs below the TCP."""
    return float(world.robot_obs()[2] - block_pose(world, color)[0][2])


def _release(world, rng, color: str, target: np.ndarray, yaw: float, approach_z: float = TRAVEL_Z) -> list[Waypoint]:
    z = target[2] + _held_offset(world, color) + 0.006
    return [_up(world, CLOSE), Waypoint(np.array([target[0], target[1], approach_z]), yaw, CLOSE),
            Waypoint(np.array([target[0], target[1], z + 0.04]), yaw, CLOSE),
            Waypoint(np.array([target[0], target[1], z]), yaw, CLOSE, speed=0.4, wait=2),
            Waypoint(np.array([target[0], target[1], z]), yaw, OPEN, wait=6),
            Waypoint(np.array([target[0], target[1], approach_z]), yaw, OPEN)]


def plan_place(world, rng, where: str) -> list[Waypoint] | None:
    state = world.snapshot()
    color = held_block(state)
    if color is None:
        return None
    half = world.scene.block_extent(color)[2] / 2
    yaw = _along_x(float(world.robot_obs()[5]))[0]
    if where == "slider":
        sides = [s for s in ("left", "right") if _compartment_free(world, s, state)]
        if not sides:
            return None
        cx = world.scene.slider_compartments()[0 if sides[rng.integers(len(sides))] == "left" else 1]
        target = np.array([cx + rng.uniform(-0.04, 0.04), SHELF_Y + rng.uniform(-0.008, 0.008), SHELF_TOP_Z + half])
    else:
        q = state.scene_obs[S.DRAWER]
        if q < 0.18:
            return None
        (x0, x1), (y0, y1) = drawer_box(world.scene, q)
        # a few spots in the drawer's front half: another block may already be there
        for _ in range(12):
            target = np.array([world.scene.drawer_x + rng.uniform(-0.03, 0.03), y0 + rng.uniform(0.035, 0.13),
                               DRAWER_FLOOR_Z + half])
            if hand_clear(world, target[0], target[1], target[2], yaw, ignore=(color,)):
                return _release(world, rng, color, target, yaw)
        return None
    if not hand_clear(world, target[0], target[1], target[2], yaw, ignore=(color,)):
        return None
    return _release(world, rng, color, target, yaw)


def plan_stack(world, rng) -> list[Waypoint] | None:
    state = world.snapshot()
    color = held_block(state)
    if color is None:
        return None
    bases = [c for c in COLORS if c != color and state.contacts[c] == {"table"}]
    for base in rng.permutation(bases) if bases else []:
        pos, base_yaw = block_pose(world, str(base))
        top = pos[2] + world.scene.block_extent(str(base))[2] / 2 + world.scene.block_extent(color)[2] / 2
        yaw_now = float(world.robot_obs()[5])
        # preferably aligned with the base (the finger axis across its short side), else across it
        aligned = _nearest([float((base_yaw + k * np.pi + np.pi) % (2 * np.pi) - np.pi) for k in (0, 1)], yaw_now)
        across = _nearest([float((base_yaw + np.pi / 2 + k * np.pi + np.pi) % (2 * np.pi) - np.pi) for k in (0, 1)],
                          yaw_now)
        for g in aligned + across:
            if hand_clear(world, pos[0], pos[1], top, g, ignore=(color, str(base))):
                return _release(world, rng, color, np.array([pos[0], pos[1], top]), g)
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
    z = pos[2] - 0.004
    g = feasible_grasp(world, color, float(world.robot_obs()[5]), z)
    if g is None:
        return None
    return _grasp(world, pos, z, g, pre=0.04) + [
        Waypoint(np.array([pos[0], pos[1], z + rng.uniform(0.06, 0.1)]), g, CLOSE, speed=0.6, wait=2)]


def plan_rotate(world, rng, color: str, direction: str) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None or state.contacts[color] != {"table"}:
        return None
    pos, _ = block_pose(world, color)
    z = pos[2] - 0.004
    sign = 1.0 if direction == "left" else -1.0
    yaw_now = float(world.robot_obs()[5])
    for g in grasp_yaws(world, color, yaw_now):
        if not hand_clear(world, pos[0], pos[1], z, g, ignore=(color,)):
            continue
        for turn in rng.permutation(np.deg2rad([120, 135, 105, 150, 90])):
            end = g + sign * turn
            if hand_clear(world, pos[0], pos[1], z, end, ignore=(color,)):
                lift = TRAVEL_Z  # turn in the air, clear of the door and the other blocks
                return _grasp(world, pos, z, g) + [
                        Waypoint(np.array([pos[0], pos[1], lift]), g, CLOSE, speed=0.7),
                        Waypoint(np.array([pos[0], pos[1], lift]), float(end), CLOSE),
                        Waypoint(np.array([pos[0], pos[1], z + 0.004]), float(end), CLOSE, speed=0.5, wait=2),
                        Waypoint(np.array([pos[0], pos[1], z + 0.004]), float(end), OPEN, wait=6),
                        Waypoint(np.array([pos[0], pos[1], TRAVEL_Z]), float(end), OPEN)]
    return None


def corridor_free(state, color: str, start: np.ndarray, end: np.ndarray, button_xy, width: float = 0.07) -> bool:
    """No other block and not the button (at ``button_xy``) within ``width`` of the straight push path."""
    a, b = start[:2], end[:2]
    obstacles = [state.scene_obs[S.block_slice(c)][:2] for c in COLORS if c != color]
    obstacles.append(np.asarray(button_xy))
    ab = b - a
    for o in obstacles:
        t = np.clip(np.dot(o - a, ab) / max(np.dot(ab, ab), 1e-9), 0, 1)
        if np.linalg.norm(a + t * ab - o) < width:
            return False
    return True


def _corridor_free(world, state, color: str, start: np.ndarray, end: np.ndarray, width: float = 0.07) -> bool:
    return corridor_free(state, color, start, end, np.array([world.scene.button_x, -0.12]), width)


def plan_push(world, rng, color: str, direction: str) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None or state.contacts[color] != {"table"}:
        return None
    pos, yaw = block_pose(world, color)
    lx, ly, _ = world.scene.block_extent(color)
    half_x = 0.5 * (lx * abs(np.cos(yaw)) + ly * abs(np.sin(yaw)))
    s = 1.0 if direction == "right" else -1.0
    z = TABLE_TOP_Z + 0.014
    start = np.array([pos[0] - s * (half_x + 0.025), pos[1], z])
    # the oracle wants 0.1 m; a block that turns while pushed moves less than the fingers
    room = (0.36 - pos[0]) if s > 0 else (pos[0] + 0.40)
    if room < 0.15:
        return None
    dist = rng.uniform(0.15, min(0.18, room))
    end = np.array([start[0] + s * (dist + 0.02), pos[1], z])
    block_end = pos[0] + s * dist
    if not _corridor_free(world, state, color, pos, np.array([block_end, pos[1]])):
        return None
    g = _along_x(float(world.robot_obs()[5]))[0]
    if not (hand_clear(world, start[0], start[1], z, g, ignore=(color,))
            and hand_clear(world, end[0], end[1], z, g, ignore=(color,))):
        return None
    return [_up(world, CLOSE), Waypoint(np.array([start[0], start[1], TRAVEL_Z]), g, CLOSE),
            Waypoint(start, g, CLOSE, speed=0.6),
            Waypoint(end, g, CLOSE, speed=0.55),
            Waypoint(np.array([end[0], end[1], TRAVEL_Z]), g, CLOSE)]


def plan_push_into_drawer(world, rng) -> list[Waypoint] | None:
    state = world.snapshot()
    q = state.scene_obs[S.DRAWER]
    if held_block(state) is not None or q < 0.18:
        return None
    dx = world.scene.drawer_x
    for color in rng.permutation(COLORS):
        color = str(color)
        pos, yaw = block_pose(world, color)
        if state.contacts[color] != {"table"} or abs(pos[0] - dx) > 0.08:
            continue
        lx, ly, _ = world.scene.block_extent(color)
        half_y = 0.5 * (lx * abs(np.sin(yaw)) + ly * abs(np.cos(yaw)))
        z = TABLE_TOP_Z + 0.014
        start = np.array([pos[0], pos[1] + half_y + 0.025, z])
        end = np.array([pos[0], -0.24 - rng.uniform(0.05, 0.07), z])
        if not _corridor_free(world, state, color, pos, np.array([pos[0], -0.26])):
            continue
        g = _along_x(float(world.robot_obs()[5]))[0]
        if not hand_clear(world, start[0], start[1], z, g, ignore=(color,)):
            continue
        return [_up(world, CLOSE), Waypoint(np.array([start[0], start[1], TRAVEL_Z]), g, CLOSE),
                Waypoint(start, g, CLOSE, speed=0.6),
                Waypoint(end, g, CLOSE, speed=0.6),
                Waypoint(np.array([end[0], end[1] - 0.02, 0.55]), g, CLOSE)]
    return None


def plan_slider(world, rng, direction: str) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None:
        return None
    q, rng_max = state.scene_obs[S.SLIDER], world.scene.slider_range
    d = rng.uniform(0.17, 0.21)
    if direction == "left":
        d = min(d, rng_max - q - 0.004)
    else:
        d = min(d, q - 0.004)
    if d < 0.165:
        return None
    hx = world.scene.slider_x + SLIDER_HANDLE[0] - q
    pos = np.array([hx, SLIDER_HANDLE[1], SLIDER_HANDLE[2] + 0.012])
    g = _along_x(float(world.robot_obs()[5]))[0]
    step = np.array([-d if direction == "left" else d, 0.0, 0.0])  # the door moves by -q in x
    return [_up(world, OPEN), Waypoint(np.array([pos[0], pos[1], TRAVEL_Z]), g, OPEN),
            Waypoint(pos, g, OPEN, speed=0.6),
            Waypoint(pos, g, CLOSE, wait=4),
            Waypoint(pos + step, g, CLOSE, speed=0.6),
            Waypoint(pos + step, g, OPEN, wait=3),
            Waypoint(np.array([pos[0] + step[0], pos[1], TRAVEL_Z]), g, OPEN)]


def plan_drawer(world, rng, action: str) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None:
        return None
    q, q_max = state.scene_obs[S.DRAWER], world.scene.drawer_range
    x = world.scene.drawer_x + rng.uniform(-0.03, 0.03)
    g = _along_x(float(world.robot_obs()[5]))[0]
    z = DRAWER_HANDLE_Z
    if action == "open":
        d = min(rng.uniform(0.16, 0.2), q_max - q - 0.003)
        if d < 0.14:
            return None
        hook = np.array([x, DRAWER_HOOK_Y - q, z])
        return [_up(world, CLOSE, 0.55), Waypoint(np.array([x, hook[1], 0.5]), g, CLOSE),
                Waypoint(hook, g, CLOSE, speed=0.6),
                Waypoint(hook - [0, d, 0], g, CLOSE, speed=0.6),
                Waypoint(hook - [0, d + 0.02, -0.15], g, CLOSE)]
    d = q - rng.uniform(0.0, 0.02)
    if d < 0.14:
        return None
    front = np.array([x, DRAWER_HANDLE_Y - q - 0.008 - 0.02, z])
    return [_up(world, CLOSE, 0.55), Waypoint(np.array([x, front[1], 0.5]), g, CLOSE),
            Waypoint(front, g, CLOSE, speed=0.6),
            Waypoint(front + [0, d, 0], g, CLOSE, speed=0.6),
            Waypoint(front + [0, d - 0.03, 0.15], g, CLOSE)]


def plan_button(world, rng, want_on: bool) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None or (state.scene_obs[S.LED] > 0.5) == want_on:
        return None
    top = np.array([world.scene.button_x, -0.12, 0.47])
    g = _along_x(float(world.robot_obs()[5]))[0]
    press = top - [0, 0, rng.uniform(0.013, 0.018)]
    return [_up(world, CLOSE), Waypoint(np.array([top[0], top[1], 0.58]), g, CLOSE),
            Waypoint(top + [0, 0, 0.02], g, CLOSE, speed=0.6),
            Waypoint(press, g, CLOSE, speed=0.4, wait=2),
            Waypoint(top + [0, 0, 0.1], g, CLOSE, speed=0.6)]


def plan_switch(world, rng, want_on: bool) -> list[Waypoint] | None:
    state = world.snapshot()
    if held_block(state) is not None or (state.scene_obs[S.LIGHTBULB] > 0.5) == want_on:
        return None
    q = state.scene_obs[S.SWITCH]
    axis = np.array(SWITCH_AXIS)
    knob = np.array([world.scene.switch_x, SWITCH_KNOB[0], SWITCH_KNOB[1]]) + q * axis
    d = rng.uniform(0.065, 0.082)
    d = min(d, SWITCH_RANGE - q - 0.002) if want_on else -min(d, q - 0.002)
    if abs(d) < 0.05:
        return None
    g = _along_x(float(world.robot_obs()[5]))[0]
    above = knob[2] + 0.07  # the far switch is out of reach at travel height
    end = knob + d * axis
    return [_up(world, OPEN, above), Waypoint(np.array([knob[0], knob[1], above]), g, OPEN),
            Waypoint(knob, g, OPEN, speed=0.6),
            Waypoint(knob, g, CLOSE, wait=4),
            Waypoint(end, g, CLOSE, speed=0.4),
            Waypoint(end, g, OPEN, wait=3),
            Waypoint(end + [0, -0.04, 0.04], g, OPEN)]


def start_ok(focus: str, world, state) -> bool:
    """Whether a start state leaves room for a holding task's end (checked before its lead-in)."""
    if focus == "place_in_drawer" and (state.scene_obs[S.DRAWER] < 0.18
                                       or any("drawer" in state.contacts[c] for c in COLORS)):
        return False  # closed, or a block already takes the drawer's front half
    if focus == "place_in_slider" and not any(_compartment_free(world, s, state) for s in ("left", "right")):
        return False
    return True


def lead_in_lifts(focus: str, lifts: list[str], world) -> list[str]:
    """The lifts that may lead into ``focus`` (here: every feasible one)."""
    return lifts


_REACH = {}


def plan_reachable(world, plan: list[Waypoint]) -> bool:
    """Whether IK reaches every waypoint of ``plan`` (from the robot's current joints)."""
    from sim.demos.reach import ReachChecker

    checker = _REACH.get(id(world))
    if checker is None:
        checker = _REACH[id(world)] = ReachChecker()
    joints = world.robot.arm_joints()
    return all(checker.reachable(wp.pos, wp.yaw, joints) for wp in plan)


def dispatch(task: str, world, rng: np.random.Generator, kit) -> list[Waypoint] | None:
    """Call the plan function of ``kit`` (a module of experts: this one, sim.demos.calvin_experts) for ``task``."""
    check_task(task)
    parts = task.split("_")
    if task.startswith("lift_"):
        return kit.plan_lift(world, rng, parts[1], parts[3])
    if task.startswith("rotate_"):
        return kit.plan_rotate(world, rng, parts[1], parts[3])
    if task == "push_into_drawer":
        return kit.plan_push_into_drawer(world, rng)
    if task.startswith("push_"):
        return kit.plan_push(world, rng, parts[1], parts[3])
    if task.startswith("move_slider_"):
        return kit.plan_slider(world, rng, parts[2])
    if task in ("open_drawer", "close_drawer"):
        return kit.plan_drawer(world, rng, parts[0])
    if task in ("place_in_slider", "place_in_drawer"):
        return kit.plan_place(world, rng, parts[2])
    if task == "stack_block":
        return kit.plan_stack(world, rng)
    if task == "unstack_block":
        return kit.plan_unstack(world, rng)
    if task.endswith("_led"):
        return kit.plan_button(world, rng, parts[1] == "on")
    return kit.plan_switch(world, rng, parts[1] == "on")


def plan(task: str, world, rng: np.random.Generator) -> list[Waypoint] | None:
    """The expert's waypoints for ``task`` from the world's current state, or None if infeasible."""
    return dispatch(task, world, rng, sys.modules[__name__])
