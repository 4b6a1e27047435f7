"""DeskWorld: one PyBullet world of a scene, the robot and both cameras.

It owns the physics (240 Hz, 8 sub-steps per 30 Hz control step), the button/LED and
switch/lightbulb logic, state get/set in CALVIN's vectors, contacts for the task oracle, and
blow-up detection. It knows nothing of tasks, policies or Gymnasium.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim import state as S
from sim.cameras import GRIPPER, STATIC, CompositeStaticCamera, MirrorGripperCamera, Renderer, gripper_view, static_view
from sim.desk import BULB_ON_RGBA, LED_ON_RGBA, OFF_RGBA, add_distractors, build_desk, distractor_pose
from sim.parts import DESK_LINK_SURFACE, DESK_LINKS, PART_IDS
from sim.robot import WORKSPACE_HIGH, WORKSPACE_LOW, ArmCommand, Panda
from sim.scene_spec import COLORS, SceneSpec, load_scene

PHYSICS_HZ = 240
CONTROL_HZ = 30
SUBSTEPS = PHYSICS_HZ // CONTROL_HZ
REL_POS_SCALE = 0.02
REL_ORN_SCALE = 0.05
BUTTON_PRESSED = 0.01
BUTTON_RELEASED = 0.006
SWITCH_ON = 0.044
ACTION_MODES = ("absolute", "relative")
CONTACT_DISTANCE = 0.002  # m: shapes this close count as touching (a block set down on a surface)


class PhysicsBlowUp(RuntimeError):
    """The simulation left the physically plausible range (NaN, bodies flung away)."""


@dataclass(eq=False)
class WorldState:
    """What the task oracle needs about one instant: the two vectors, contacts and velocities."""

    robot_obs: np.ndarray
    scene_obs: np.ndarray
    contacts: dict[str, frozenset[str]] = field(default_factory=dict)  # block colour -> names it touches
    block_velocity: dict[str, np.ndarray] = field(default_factory=dict)  # colour -> (vx, vy, vz, wx, wy, wz)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, WorldState):
            return NotImplemented
        return (np.array_equal(self.robot_obs, other.robot_obs) and np.array_equal(self.scene_obs, other.scene_obs)
                and self.contacts == other.contacts and self.block_velocity.keys() == other.block_velocity.keys()
                and all(np.array_equal(v, other.block_velocity[k]) for k, v in self.block_velocity.items()))


def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


class DeskWorld:
    """A scene in its own PyBullet client (DIRECT, CPU renderer); several may live in one process."""

    def __init__(self, scene: str | SceneSpec = "A", shift=None) -> None:
        """``shift``: a visual shift (sim.shift_spec: a name, "name:1", a Shift or None) for the cameras
        and textures of this world; the physics is the scene's own either way."""
        from sim.shift_spec import load_shift

        self.shift = load_shift(shift)
        self.scene = self.shift.scene(load_scene(scene))
        self._build_physics()
        self._build_cameras()
        self.neutral_robot_obs = self.robot_obs()  # the Panda is built at CALVIN's neutral pose

    def _build_cameras(self) -> None:
        """The cameras' private render clients, which mirror the physics state (sim.cameras)."""
        self.static_composite = CompositeStaticCamera(self)
        self.gripper_mirror = MirrorGripperCamera(self)

    def _build_physics(self) -> None:
        """A new physics client with the desk and the Panda, and the Python-side state of a new world."""
        from sim.bullet import new_client

        self.p = p = new_client()
        p.setTimeStep(1.0 / PHYSICS_HZ)
        p.setGravity(0, 0, -9.81)
        p.setPhysicsEngineParameter(numSolverIterations=50, deterministicOverlappingPairs=1)
        self.handles = build_desk(p, self.scene)
        self.desk = self.handles.desk
        self.blocks = self.handles.blocks
        self.robot = Panda(p)
        # a shift's distractors: in the physics, never in the oracle's contacts (_contact_bodies), background in seg
        self.distractors = add_distractors(p, self.shift.distractors)
        self._body_name = {self.robot.uid: "robot", self.handles.plane: "floor",
                           **{uid: f"{c}_block" for c, uid in self.blocks.items()}}
        body_part = {self.robot.uid: PART_IDS["robot"], self.handles.plane: PART_IDS["background"],
                     **{uid: PART_IDS[f"{c}_block"] for c, uid in self.blocks.items()},
                     **{uid: PART_IDS["background"] for uid in self.distractors}}
        light = self.shift.render_options()
        self.static_cam = Renderer(p, STATIC, body_part, self.desk, light)
        self.gripper_cam = Renderer(p, GRIPPER, body_part, self.desk, light)
        self._j = DESK_LINKS
        self._contact_bodies = (self.desk, self.robot.uid, self.handles.plane, *self.blocks.values())
        self.led_on = False
        self.bulb_on = False
        self._button_was_pressed = False
        self._shown_lights: tuple[bool, bool] | None = None
        self.target_pos = np.zeros(3)
        self.target_euler = np.zeros(3)

    def renew(self) -> None:
        """Replace the physics client and the cameras' render clients by newly built ones: afterwards the
        world steps and renders exactly like a new DeskWorld.

        set_state does not make a used world a new one: the physics client keeps collision and solver
        bookkeeping that no reset call reaches (neither restoreState of a snapshot taken when new nor moving
        every body apart clears it), so the same actions from the same state can give results that differ by
        ~1e-7 and grow. The render clients keep state too: after a recording that left the lightbulb on, a
        later recording's static images differed from a new world's by one level in a few pixels (A,
        push_blue_block_right, rep 0, after A rotate_red_block_left: 9 values in one of 270 frames), so
        a data set's frames depended on which recordings each worker had run before, that is on
        scheduling. sim.demos.collect renews a reused world before each recording and sim.env before each
        episode after the first, so that neither depends on what its process ran before. Anything holding
        the old ``world.p`` must fetch it again."""
        old = self.p
        self._build_physics()
        try:
            old.disconnect()
        except Exception:  # already gone
            pass
        self.static_composite.close()
        self.gripper_mirror.close()
        self._build_cameras()

    def close(self) -> None:
        self.static_composite.close()
        self.gripper_mirror.close()
        try:
            self.p.disconnect()
        except Exception:  # already gone
            pass

    # ------------------------------------------------------------------ state
    def joint(self, name: str) -> float:
        return float(self.p.getJointState(self.desk, self._j[name])[0])

    def robot_obs(self) -> np.ndarray:
        pos, quat = self.robot.tcp_pose()
        euler = np.array(self.p.getEulerFromQuaternion(quat.tolist()))
        return np.concatenate([pos, euler, [self.robot.gripper_width()], self.robot.arm_joints(),
                               [self.robot.gripper_action]])

    def scene_obs(self) -> np.ndarray:
        out = [self.joint("slider"), self.joint("drawer"), self.joint("button"), self.joint("switch"),
               float(self.bulb_on), float(self.led_on)]
        for color in COLORS:
            pos, quat = self.p.getBasePositionAndOrientation(self.blocks[color])
            out.extend(pos)
            out.extend(self.p.getEulerFromQuaternion(quat))
        return np.asarray(out, dtype=np.float64)

    def set_state(self, robot_obs, scene_obs) -> None:
        """Reset robot and scene to CALVIN vectors. The lightbulb follows the switch (level-triggered)."""
        robot_obs = S.check_vector("robot_obs", robot_obs, S.ROBOT_OBS_DIM)
        scene_obs = S.check_vector("scene_obs", scene_obs, S.SCENE_OBS_DIM)
        p = self.p
        self.robot.reset(robot_obs[S.ARM_JOINTS], robot_obs[S.GRIPPER_WIDTH], robot_obs[S.GRIPPER_ACTION])
        limits = {"slider": self.scene.slider_range, "drawer": self.scene.drawer_range, "button": 0.02, "switch": 0.088}
        for name, idx in (("slider", S.SLIDER), ("drawer", S.DRAWER), ("button", S.BUTTON), ("switch", S.SWITCH)):
            q = float(np.clip(scene_obs[idx], 0.0, limits[name]))
            p.resetJointState(self.desk, self._j[name], q, 0.0)
        for color in COLORS:
            pose = scene_obs[S.block_slice(color)]
            p.resetBasePositionAndOrientation(self.blocks[color], pose[:3].tolist(),
                                              p.getQuaternionFromEuler(pose[3:].tolist()))
            p.resetBaseVelocity(self.blocks[color], [0, 0, 0], [0, 0, 0])
        for uid, d in zip(self.distractors, self.shift.distractors):
            pos, quat = distractor_pose(d)
            p.resetBasePositionAndOrientation(uid, pos, quat)
            p.resetBaseVelocity(uid, [0, 0, 0], [0, 0, 0])
        self.led_on = bool(scene_obs[S.LED] > 0.5)
        self.bulb_on = self.joint("switch") > SWITCH_ON
        self._button_was_pressed = self.joint("button") > BUTTON_PRESSED
        self._show_lights()
        p.performCollisionDetection()
        self.target_pos, quat = self.robot.tcp_pose()
        self.target_euler = np.array(p.getEulerFromQuaternion(quat.tolist()))

    def _show_lights(self) -> None:
        shown = (self.led_on, self.bulb_on)
        if shown == self._shown_lights:
            return
        self.p.changeVisualShape(self.desk, self._j["led"], rgbaColor=LED_ON_RGBA if self.led_on else OFF_RGBA)
        self.p.changeVisualShape(self.desk, self._j["lightbulb"], rgbaColor=BULB_ON_RGBA if self.bulb_on else OFF_RGBA)
        self._shown_lights = shown

    # ---------------------------------------------------------------- actions
    def check_action(self, action, mode: str) -> np.ndarray:
        """Validate an action; errors name the bad value and the valid range."""
        if mode not in ACTION_MODES:
            raise ValueError(f"unknown action mode {mode!r}; choose one of: {', '.join(ACTION_MODES)}")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (7,):
            raise ValueError(f"action must have shape (7,) (xyz, euler xyz, gripper), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action has non-finite values: {a.tolist()}")
        if not -1.0 <= a[6] <= 1.0:
            raise ValueError(f"gripper action {a[6]} out of range; valid: -1 (close) to 1 (open)")
        if mode == "relative":
            bad = [(i, float(v)) for i, v in enumerate(a[:6]) if abs(v) > 1.0 + 1e-6]
            if bad:
                raise ValueError(f"relative action out of range at (index, value) {bad}; valid: -1 to 1")
        else:
            for i in range(3):
                if not WORKSPACE_LOW[i] <= a[i] <= WORKSPACE_HIGH[i]:
                    raise ValueError(f"absolute TCP {'xyz'[i]}={a[i]:.3f} outside the workspace "
                                     f"[{WORKSPACE_LOW[i]}, {WORKSPACE_HIGH[i]}]")
        return a

    def step(self, action, mode: str = "relative") -> None:
        """Apply one 30 Hz control step (8 physics steps). Raises PhysicsBlowUp if physics fails."""
        a = self.check_action(action, mode)
        if mode == "relative":
            self.target_pos = np.clip(self.target_pos + REL_POS_SCALE * a[:3], WORKSPACE_LOW, WORKSPACE_HIGH)
            self.target_euler = wrap_angle(self.target_euler + REL_ORN_SCALE * a[3:6])
        else:
            self.target_pos = a[:3].copy()
            self.target_euler = wrap_angle(a[3:6])
        quat = np.array(self.p.getQuaternionFromEuler(self.target_euler.tolist()))
        self.robot.command(ArmCommand(self.target_pos, quat, gripper_open=a[6] > 0))
        for _ in range(SUBSTEPS):
            self.p.stepSimulation()
            q = self.joint("button")
            if not self._button_was_pressed and q > BUTTON_PRESSED:  # a new press toggles the LED
                self.led_on = not self.led_on
                self._button_was_pressed = True
            elif self._button_was_pressed and q < BUTTON_RELEASED:  # hysteresis: a jitter is not a press
                self._button_was_pressed = False
        self.bulb_on = self.joint("switch") > SWITCH_ON
        self._show_lights()
        self._check_physics()

    def _check_physics(self) -> None:
        for color, uid in self.blocks.items():
            pos, _ = self.p.getBasePositionAndOrientation(uid)
            lin, ang = self.p.getBaseVelocity(uid)
            values = np.array([*pos, *lin, *ang])
            if not np.all(np.isfinite(values)):
                raise PhysicsBlowUp(f"{color} block state is not finite: {values.tolist()}")
            if abs(pos[0]) > 3 or abs(pos[1]) > 3 or not -0.5 < pos[2] < 3:
                raise PhysicsBlowUp(f"{color} block flung to {np.round(pos, 2).tolist()}")
            if np.linalg.norm(lin) > 20 or np.linalg.norm(ang) > 200:
                raise PhysicsBlowUp(f"{color} block moving at {np.linalg.norm(lin):.1f} m/s, "
                                    f"{np.linalg.norm(ang):.0f} rad/s")
        if not np.all(np.isfinite(self.robot.arm_joints())):
            raise PhysicsBlowUp("robot joint state is not finite")

    # --------------------------------------------------------------- contacts
    def contact_names(self, uid: int) -> frozenset[str]:
        """Names of everything body ``uid`` touches (within CONTACT_DISTANCE): 'robot', 'table',
        'drawer', 'slider_shelf', 'slider_door', 'red_block', 'floor', ..."""
        names = set()
        for other in self._contact_bodies:
            if other == uid:
                continue
            for c in self.p.getClosestPoints(bodyA=uid, bodyB=other, distance=CONTACT_DISTANCE):
                if other == self.desk:
                    names.add(DESK_LINK_SURFACE[c[4]])
                else:
                    names.add(self._body_name[other])
                    break
        return frozenset(names)

    def snapshot(self) -> WorldState:
        return WorldState(
            robot_obs=self.robot_obs(), scene_obs=self.scene_obs(),
            contacts={c: self.contact_names(uid) for c, uid in self.blocks.items()},
            block_velocity={c: np.array([*v[0], *v[1]]) for c, uid in self.blocks.items()
                            for v in [self.p.getBaseVelocity(uid)]},
        )

    def penetrations(self, tolerance: float = 0.002) -> list[tuple[str, str, float]]:
        """Pairs of bodies whose shapes overlap by more than ``tolerance`` metres."""
        self.p.performCollisionDetection()
        out = []
        for color, uid in self.blocks.items():
            for c in self.p.getContactPoints(bodyA=uid):
                if c[8] < -tolerance and c[2] != uid:
                    other = ("desk:" + DESK_LINK_SURFACE[c[4]] if c[2] == self.desk
                             else self._body_name.get(c[2], str(c[2])))
                    out.append((f"{color}_block", other, float(c[8])))
        return out

    # ---------------------------------------------------------------- cameras
    def render_static(self, *, segmentation: bool = False, depth: bool = False, composite: bool = True
                      ) -> dict[str, np.ndarray]:
        """The static view; ``composite=False`` renders the whole world directly (slower, same image). A
        shift with shadows always renders directly (a shadow falls across the composite's layers)."""
        if composite and not self.shift.shadows:
            return self.static_composite.render(segmentation=segmentation, depth=depth)
        out = self.static_cam.render(static_view(self.p, self.shift), segmentation=segmentation, depth=depth)
        out.pop("zbuf")
        return out

    def render_gripper(self, *, segmentation: bool = False, depth: bool = False, mirror: bool = True
                       ) -> dict[str, np.ndarray]:
        """The gripper view; ``mirror=False`` renders it in the physics client (slower, same image)."""
        pos, quat = self.robot.tcp_pose()
        if mirror:
            return self.gripper_mirror.render(pos, quat, segmentation=segmentation, depth=depth)
        out = self.gripper_cam.render(gripper_view(self.p, pos, quat), segmentation=segmentation, depth=depth)
        out.pop("zbuf")
        return out
