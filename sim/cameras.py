"""The static and gripper cameras: CALVIN-like poses and intrinsics, PyBullet's CPU renderer.

Each render gives RGB (uint8) and, on request, depth (float32, metres) and a ground-truth part
segmentation (uint8 ids from sim.parts.PART_IDS).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.parts import DESK_LINK_PART, PART_IDS


@dataclass(frozen=True)
class CameraSpec:
    width: int
    height: int
    fov: float  # vertical, degrees
    near: float
    far: float


# CALVIN's static camera is at (2.871, -2.167, 2.555) looking at (-0.026, -0.030, 0.392) with a
# 10 degree field of view. Our desk is a little wider than the part of CALVIN's desk that view
# shows, so the field of view is widened to keep the whole desk in the image.
STATIC = CameraSpec(200, 200, 12.5, 0.01, 10.0)
STATIC_EYE = np.array([2.871, -2.167, 2.555])
STATIC_TARGET = np.array([0.0, -0.06, 0.45])
STATIC_UP = np.array([0.404, 0.226, 0.886])
GRIPPER = CameraSpec(84, 84, 75.0, 0.01, 2.0)
GRIPPER_BACK = 0.10  # eye this far behind the TCP, along the fingers


def projection(spec: CameraSpec, client) -> list[float]:
    return client.computeProjectionMatrixFOV(spec.fov, spec.width / spec.height, spec.near, spec.far)


def static_view(client, shift=None) -> list[float]:
    """The static camera's view matrix; ``shift`` (a sim.shift_spec.Shift) may move it."""
    eye, target, up = (STATIC_EYE, STATIC_TARGET, STATIC_UP) if shift is None else \
        shift.static_pose(STATIC_EYE, STATIC_TARGET, STATIC_UP)
    return client.computeViewMatrix(list(map(float, eye)), list(map(float, target)), list(map(float, up)))


def gripper_view(client, tcp_pos: np.ndarray, tcp_quat: np.ndarray) -> list[float]:
    """View matrix of the camera on the hand: behind the TCP, looking along the fingers."""
    rot = np.array(client.getMatrixFromQuaternion(tcp_quat.tolist())).reshape(3, 3)
    forward, up = rot[:, 2], -rot[:, 0]
    eye = tcp_pos - GRIPPER_BACK * forward + 0.03 * up
    return client.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist())


class Renderer:
    """Renders one camera; turns PyBullet's body/link segmentation into part ids."""

    def __init__(self, client, spec: CameraSpec, body_part: dict[int, int], desk_uid: int,
                 options: dict | None = None) -> None:
        self.p, self.spec = client, spec
        self.options = dict(options or {})  # extra getCameraImage arguments: a shift's light
        self.proj = projection(spec, client)
        # segmentation lookup: PyBullet encodes uid + ((link + 1) << 24)
        self._lut = {}
        for uid, part in body_part.items():
            self._lut[uid] = part
        for link, name in DESK_LINK_PART.items():
            self._lut[desk_uid + ((link + 1) << 24)] = PART_IDS[name]
        self._desk = desk_uid

    def render(self, view: list[float], *, segmentation: bool = False, depth: bool = False) -> dict[str, np.ndarray]:
        p, s = self.p, self.spec
        flags = p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX if segmentation else p.ER_NO_SEGMENTATION_MASK
        opts = {"shadow": 0, **self.options}
        w, h, rgba, zbuf, seg = p.getCameraImage(s.width, s.height, view, self.proj, renderer=p.ER_TINY_RENDERER,
                                                 flags=flags, **opts)
        out = {"rgb": np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy(),
               "zbuf": np.asarray(zbuf, dtype=np.float32).reshape(h, w)}
        if depth:
            out["depth"] = self.metric_depth(out["zbuf"])
        if segmentation:
            out["seg"] = self._parts(np.asarray(seg, dtype=np.int64).reshape(h, w))
        return out

    def metric_depth(self, zbuf: np.ndarray) -> np.ndarray:
        s = self.spec
        return (s.far * s.near / (s.far - (s.far - s.near) * zbuf)).astype(np.float32)

    def _parts(self, raw: np.ndarray) -> np.ndarray:
        out = np.zeros(raw.shape, dtype=np.uint8)
        for value in np.unique(raw):
            if value < 0:
                continue
            part = self._lut.get(int(value))
            if part is None:
                part = self._lut.get(int(value) & ((1 << 24) - 1), 0)
            out[raw == value] = part
        return out


class _Mirror:
    """A private render client that mirrors the physics state: the robot's joints, the desk's joints,
    the blocks', the distractors' poses, the lights' colours. Subclasses set ``world``, ``p``,
    ``_robot``, ``_robot_joints``, ``_desk``, ``_blocks``, ``_distractors`` and ``_lights``."""

    def close(self) -> None:
        try:
            self.p.disconnect()
        except Exception:
            pass

    def _sync(self) -> None:
        from sim.desk import BULB_ON_RGBA, LED_ON_RGBA, OFF_RGBA
        from sim.parts import DESK_LINKS

        w, c = self.world, self.p
        for j, st in zip(self._robot_joints, w.p.getJointStates(w.robot.uid, self._robot_joints)):
            c.resetJointState(self._robot, j, st[0])
        for name in ("drawer", "slider", "button", "switch") if self._desk is not None else ():
            j = DESK_LINKS[name]
            c.resetJointState(self._desk, j, w.p.getJointState(w.desk, j)[0])
        for color, uid in w.blocks.items():
            pos, orn = w.p.getBasePositionAndOrientation(uid)
            c.resetBasePositionAndOrientation(self._blocks[color], pos, orn)
        for mine, uid in zip(self._distractors, getattr(w, "distractors", ())):
            pos, orn = w.p.getBasePositionAndOrientation(uid)
            c.resetBasePositionAndOrientation(mine, pos, orn)
        lights = (w.led_on, w.bulb_on)
        if lights != self._lights and self._desk is not None:
            c.changeVisualShape(self._desk, DESK_LINKS["led"], rgbaColor=LED_ON_RGBA if w.led_on else OFF_RGBA)
            c.changeVisualShape(self._desk, DESK_LINKS["lightbulb"], rgbaColor=BULB_ON_RGBA if w.bulb_on else OFF_RGBA)
            self._lights = lights


class CompositeStaticCamera(_Mirror):
    """The static camera, rendered as a fixed background plus the parts that move.

    The static camera never moves, and most of what it sees (floor, desk body, shelf) never
    moves either. Those are rendered once, with depth, in a private client; each frame renders
    only the robot, blocks, drawer, slider, button, switch and lights in a second private client
    that mirrors the physics state, and a per-pixel depth test merges the two. The result equals
    a direct render of the whole world (tests/test_sim_render.py checks this) at about half the cost.

    With ``desk_layer`` (the default) the desk's moving parts (drawer, slider, button, switch and
    the lights) get a client of their own, rendered and merged with the background only when one
    of them has moved or changed colour, so that most frames render only the robot and the blocks.
    The images are the same as the two-layer composite's (tests/test_sim_scenes.py checks this
    on replayed demonstrations).
    """

    def __init__(self, world, desk_layer: bool = True) -> None:
        from sim.bullet import new_client

        from sim.desk import ALL_PARTS, STATIC_PARTS, build_desk
        from sim.robot import BASE_POSITION, low_poly_urdf

        self.world = world
        shift = getattr(world, "shift", None)
        light = shift.render_options() if shift is not None else {}
        bg = new_client()
        handles = build_desk(bg, world.scene, visible=STATIC_PARTS)
        bg_view = static_view(bg, shift)
        background = Renderer(bg, STATIC, {handles.plane: PART_IDS["background"]}, handles.desk, light)
        self._bg = background.render(bg_view, segmentation=True)
        bg.disconnect()

        self.desk_layer = desk_layer
        moving = ALL_PARTS - STATIC_PARTS
        self._mid = None
        if desk_layer:
            self._mid = mid = new_client()
            mh = build_desk(mid, world.scene, visible=moving - {"blocks"})
            self._mid_desk = mh.desk
            self._mid_renderer = Renderer(mid, STATIC, {}, mh.desk, light)
            self._mid_view = static_view(mid, shift)
            self._mid_key: tuple | None = None
            self._under: dict[str, np.ndarray] | None = None
        self.p = dyn = new_client()
        handles = build_desk(dyn, world.scene, visible={"blocks"} if desk_layer else moving)
        self._desk, self._blocks = handles.desk, handles.blocks
        self._robot = dyn.loadURDF(str(low_poly_urdf()), BASE_POSITION, useFixedBase=True,
                                   flags=dyn.URDF_ENABLE_CACHED_GRAPHICS_SHAPES)
        from sim.desk import add_distractors

        self._distractors = add_distractors(dyn, shift.distractors if shift is not None else [])
        body_part = {self._robot: PART_IDS["robot"], handles.plane: PART_IDS["background"],
                     **{uid: PART_IDS[f"{c}_block"] for c, uid in handles.blocks.items()},
                     **{uid: PART_IDS["background"] for uid in self._distractors}}
        self._renderer = Renderer(dyn, STATIC, body_part, handles.desk, light)
        self._view = static_view(dyn, shift)
        self._robot_joints = list(range(dyn.getNumJoints(self._robot)))
        self._lights: tuple | None = None
        if desk_layer:  # the desk's parts are the middle layer's: here its body would draw its collision shapes
            dyn.removeBody(handles.desk)  # (last, so that no later body takes its id)
            self._desk = None

    def close(self) -> None:
        super().close()
        if self._mid is not None:
            try:
                self._mid.disconnect()
            except Exception:
                pass

    def _desk_below(self, segmentation: bool) -> dict[str, np.ndarray]:
        """The background with the desk's moving parts merged in, rendered again only when they changed."""
        from sim.desk import BULB_ON_RGBA, LED_ON_RGBA, OFF_RGBA
        from sim.parts import DESK_LINKS

        w, c = self.world, self._mid
        joints = [DESK_LINKS[n] for n in ("drawer", "slider", "button", "switch")]
        key = (tuple(w.p.getJointState(w.desk, j)[0] for j in joints), w.led_on, w.bulb_on)
        if key != self._mid_key or (segmentation and "seg" not in self._under):
            for j, q in zip(joints, key[0]):
                c.resetJointState(self._mid_desk, j, q)
            if self._mid_key is None or key[1:] != self._mid_key[1:]:
                c.changeVisualShape(self._mid_desk, DESK_LINKS["led"], rgbaColor=LED_ON_RGBA if w.led_on else OFF_RGBA)
                c.changeVisualShape(self._mid_desk, DESK_LINKS["lightbulb"],
                                    rgbaColor=BULB_ON_RGBA if w.bulb_on else OFF_RGBA)
            mid = self._mid_renderer.render(self._mid_view, segmentation=segmentation)
            front = mid["zbuf"] < self._bg["zbuf"]
            under = {"rgb": np.where(front[..., None], mid["rgb"], self._bg["rgb"]),
                     "zbuf": np.minimum(mid["zbuf"], self._bg["zbuf"]), "mid": front}
            if segmentation:
                under["seg"] = np.where(front, mid["seg"], self._bg["seg"])
            self._under, self._mid_key = under, key
        return self._under

    def render(self, *, segmentation: bool = False, depth: bool = False) -> dict[str, np.ndarray]:
        self._sync()
        below = self._desk_below(segmentation) if self.desk_layer else self._bg
        fg = self._renderer.render(self._view, segmentation=segmentation)
        front = fg["zbuf"] < below["zbuf"]
        if self.desk_layer:
            # in one pass the robot and blocks, drawn after the desk's parts, win a tie of depth with them
            # (not with the background, which is merged as before)
            front |= (fg["zbuf"] == below["zbuf"]) & below["mid"]
        front = front[..., None]
        out = {"rgb": np.where(front, fg["rgb"], below["rgb"])}
        zbuf = np.minimum(fg["zbuf"], below["zbuf"])
        if depth:
            out["depth"] = self._renderer.metric_depth(zbuf)
        if segmentation:
            out["seg"] = np.where(front[..., 0], fg["seg"], below["seg"])
        return out


class MirrorGripperCamera(_Mirror):
    """The gripper camera, rendered in a private client that mirrors the physics state, with the floor
    created last.

    PyBullet's CPU renderer draws bodies in the order they were made, and tests depth before shading
    a pixel. In the physics client the floor comes first, so wherever the hand looks down at the desk
    the whole floor is shaded and then overdrawn. Made last, the floor's hidden pixels fail the depth
    test and cost almost nothing: about 1 ms less per frame. The image is the same, as
    tests/test_sim_scenes.py checks on replayed demonstrations.
    """

    def __init__(self, world) -> None:
        from sim.bullet import new_client

        from sim.desk import ALL_PARTS, add_distractors, add_floor, build_desk
        from sim.robot import BASE_POSITION, low_poly_urdf

        self.world = world
        shift = getattr(world, "shift", None)
        self.p = c = new_client()
        handles = build_desk(c, world.scene, visible=ALL_PARTS - {"floor"})
        self._desk, self._blocks = handles.desk, handles.blocks
        self._robot = c.loadURDF(str(low_poly_urdf()), BASE_POSITION, useFixedBase=True,
                                 flags=c.URDF_ENABLE_CACHED_GRAPHICS_SHAPES)
        self._distractors = add_distractors(c, shift.distractors if shift is not None else [])
        plane = add_floor(c)
        body_part = {self._robot: PART_IDS["robot"], plane: PART_IDS["background"],
                     **{uid: PART_IDS[f"{k}_block"] for k, uid in handles.blocks.items()},
                     **{uid: PART_IDS["background"] for uid in self._distractors}}
        self._renderer = Renderer(c, GRIPPER, body_part, handles.desk,
                                  shift.render_options() if shift is not None else {})
        self._robot_joints = list(range(c.getNumJoints(self._robot)))
        self._lights: tuple | None = None

    def render(self, tcp_pos: np.ndarray, tcp_quat: np.ndarray, *, segmentation: bool = False,
               depth: bool = False) -> dict[str, np.ndarray]:
        self._sync()
        out = self._renderer.render(gripper_view(self.p, tcp_pos, tcp_quat), segmentation=segmentation, depth=depth)
        out.pop("zbuf")
        return out
