"""The procedural desk (one multibody of primitives) and the three blocks, built from a SceneSpec.

World frame as CALVIN's: robot base at (-0.34, -0.46, 0.24), the robot faces +y, table top at
z = 0.44. The desk spans x -0.5..0.5 and y -0.24..0.17; behind the work area stands a shelf with
two compartments and a sliding door, a switch housing with the lightbulb on top, and a back wall
holding the LED. The drawer sits under the table top and opens toward the robot (-y).
"""

from __future__ import annotations

from dataclasses import dataclass

from sim.parts import DESK_LINKS
from sim.scene_spec import COLORS, SceneSpec, Texture
from sim.textures import checker_file, texture_file

TABLE_TOP_Z = 0.44
SHELF_TOP_Z = 0.46  # surface of the shelf compartments' floor
CABINET_Y = 0.03  # the shelf, back wall and switch housing stand this far behind y = 0
SHELF_Y = 0.05 + CABINET_Y  # centre of the compartments in y
DRAWER_ORIGIN = (-0.08, 0.28)  # (y, z) of the drawer link at joint 0; floor top at z 0.29
DRAWER_FLOOR_Z = 0.29
HANDLE_RGBA = (0.22, 0.22, 0.24, 1.0)
BLOCK_RGBA = {"red": (1.0, 0.0, 0.0, 1.0), "blue": (0.0, 0.0, 1.0, 1.0), "pink": (1.0, 0.0, 1.0, 1.0)}
OFF_RGBA = (1.0, 1.0, 1.0, 1.0)
LED_ON_RGBA = (0.0, 1.0, 0.0, 1.0)
BULB_ON_RGBA = (1.0, 1.0, 0.0, 1.0)
WHITE = (1.0, 1.0, 1.0, 1.0)

# Where the handles are (world frame, at joint value 0), for scripted experts.
DRAWER_HANDLE_OFFSET = -0.238  # bar centre from the drawer link, in y
DRAWER_HANDLE_Y = DRAWER_ORIGIN[0] + DRAWER_HANDLE_OFFSET  # bar centre at q = 0; it moves by -q in y
DRAWER_HOOK_Y = DRAWER_HANDLE_Y + 0.028  # between bar and front panel, where closed fingers pull from
DRAWER_HANDLE_Z = DRAWER_ORIGIN[1] + 0.05
SLIDER_HANDLE = (0.17 - 0.10, -0.045 + 0.03, 0.532)  # (x offset from slider_x, y, z); it moves by -q in x
SWITCH_KNOB = (-0.08, 0.50)  # (y, z) at joint value 0
SWITCH_ROD = 0.14  # length of the rod from the knob into the housing

# Joint axes in the link frame and what they do.
SWITCH_AXIS = (0.0, -0.5, 0.866)  # up and toward the robot (CALVIN: up and back; ours must stay in reach)
SWITCH_RANGE = 0.088
BUTTON_RANGE = 0.02
JOINT_FRICTION_FORCE = 4.0
BUTTON_SPRING_FORCE = 5.0  # N  # CALVIN's weak velocity motor that keeps doors where they are left


@dataclass
class DeskHandles:
    """Body ids of what was built, and the scene it was built from."""

    desk: int
    blocks: dict[str, int]
    plane: int
    scene: SceneSpec


class _Link:
    """Boxes/cylinders/spheres of one link, collected before creating the multibody."""

    def __init__(self, client, textured: Texture | None = None) -> None:
        self.p, self.texture = client, textured
        self.col: list[dict] = []
        self.vis: list[dict] = []

    def box(self, center, half, rgba=WHITE, collide=True):
        self._add(self.p.GEOM_BOX, center, rgba, collide, halfExtents=list(half))
        return self

    def cylinder(self, center, radius, length, rgba=WHITE, collide=True):
        self._add(self.p.GEOM_CYLINDER, center, rgba, collide, radius=radius, length=length)
        return self

    def sphere(self, center, radius, rgba=WHITE, collide=True):
        self._add(self.p.GEOM_SPHERE, center, rgba, collide, radius=radius)
        return self

    def _add(self, shape, center, rgba, collide, **geom):
        self.vis.append(dict(shapeType=shape, center=list(center), rgba=list(rgba), **geom))
        if collide:
            self.col.append(dict(shapeType=shape, center=list(center), **geom))

    def shapes(self, speck: tuple | None = None) -> tuple[int, int]:
        """Collision and visual shape ids; with ``speck``, the visual is a 1 mm sphere there instead."""
        p = self.p
        if speck is not None:
            self.vis = [dict(shapeType=p.GEOM_SPHERE, center=list(speck), rgba=list(WHITE), radius=0.001)]
        def arrays(items, with_color):
            out = dict(shapeTypes=[i["shapeType"] for i in items],
                       halfExtents=[i.get("halfExtents", [0, 0, 0]) for i in items],
                       radii=[i.get("radius", 0.0) for i in items],
                       lengths=[i.get("length", 0.0) for i in items],
                       fileNames=["" for _ in items],
                       meshScales=[[1, 1, 1] for _ in items],
                       planeNormals=[[0, 0, 1] for _ in items])
            key = "visualFramePositions" if with_color else "collisionFramePositions"
            out[key] = [i["center"] for i in items]
            if with_color:
                out["rgbaColors"] = [i["rgba"] for i in items]
            return out
        col = p.createCollisionShapeArray(**arrays(self.col, False)) if self.col else -1
        vis = p.createVisualShapeArray(**arrays(self.vis, True))
        return col, vis


ALL_PARTS = frozenset({"floor", "desk", "blocks", *DESK_LINKS})
STATIC_PARTS = frozenset({"floor", "desk", "shelf"})  # what never moves or changes colour


def add_floor(client) -> int:
    """The checkered floor plane (a thin textured box for the cameras); returns its id."""
    p = client
    floor_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[2.5, 2.5, 0.001], rgbaColor=[1, 1, 1, 1])
    plane = p.createMultiBody(0, p.createCollisionShape(p.GEOM_PLANE), floor_vis, [0, 0, 0])
    p.changeVisualShape(plane, -1, textureUniqueId=p.loadTexture(str(checker_file())))
    return plane


def build_desk(client, scene: SceneSpec, visible: frozenset[str] = ALL_PARTS) -> DeskHandles:
    """Create floor, desk and blocks for ``scene`` in ``client``; return their ids.

    Parts not in ``visible`` (names: floor, desk, blocks and the desk's links) get no visual
    shape; the static camera uses this to render the parts that never move only once.
    Hidden floor and blocks are not created at all: PyBullet's renderer would draw their
    collision shapes in place of a missing visual.
    """
    p = client
    plane = add_floor(p) if "floor" in visible else -1

    sx, bx, dx, swx = scene.slider_x, scene.button_x, scene.drawer_x, scene.switch_x
    base = _Link(p, scene.desk_texture)
    base.box((0, -0.035, TABLE_TOP_Z - 0.02), (0.5, 0.205, 0.02))  # table top, y -0.24..0.17
    for lx in (-0.46, 0.46):
        for ly in (-0.20, 0.13):
            base.box((lx, ly, 0.20), (0.025, 0.025, 0.20))
    base.box((0, 0.125 + CABINET_Y, 0.57), (0.5, 0.015, 0.13))  # back wall, up to z 0.70
    base.box((swx, SHELF_Y, 0.51), (0.05, 0.06, 0.07))  # switch housing; the lightbulb sits on it
    # panels under the table top beside the drawer, so the desk reads as a cabinet desk
    for side in (-1, 1):
        edge = dx + side * 0.165
        far = side * 0.5
        lo, hi = sorted((edge, far))
        if hi - lo > 0.02:
            base.box(((lo + hi) / 2, -0.235, 0.33), ((hi - lo) / 2, 0.005, 0.07), collide=False)

    shelf = _Link(p, scene.desk_texture)  # link frame at (slider_x, SHELF_Y, table top)
    shelf.box((0.015, 0, 0.01), (0.305, 0.06, 0.01))  # floor plate, top at z 0.46
    for wx in (-0.29, 0.015, 0.32):
        shelf.box((wx, 0, 0.05), (0.005, 0.06, 0.03))  # side walls and the divider, 6 cm high

    drawer = _Link(p, scene.drawer_texture)  # link frame at (drawer_x, -0.08, 0.28) + q * (0, -1, 0)
    drawer.box((0, 0, 0.005), (0.15, 0.155, 0.005))  # floor, top at z 0.29
    for wx in (-0.145, 0.145):
        drawer.box((wx, 0, 0.035), (0.005, 0.155, 0.025))  # side walls, 5 cm high: the hand clears them
    drawer.box((0, 0.15, 0.035), (0.15, 0.005, 0.025))  # back
    drawer.box((0, -0.16, 0.055), (0.165, 0.01, 0.065))  # front panel, y -0.25..-0.23
    # a bar 6 cm in front of the drawer's front panel on two standoffs: closed fingers hook behind it
    # while the hand stays clear of the table top's front edge
    drawer_handle = _Link(p).box((0, 0, 0), (0.06, 0.008, 0.01), HANDLE_RGBA)
    for sx_ in (-0.055, 0.055):
        drawer_handle.box((sx_, 0.038, 0), (0.005, 0.030, 0.008), HANDLE_RGBA)

    slider = _Link(p, scene.slider_texture).box((0, 0, 0), (0.15, 0.005, 0.06))  # door, z 0.46..0.58
    slider_handle = _Link(p).box((0, 0, 0), (0.01, 0.015, 0.045), HANDLE_RGBA)
    button = _Link(p).cylinder((0, 0, 0), 0.03, 0.03, OFF_RGBA)
    # the switch: a knob on a rod that comes out of the housing; it slides up and back
    switch = _Link(p).box((0, 0, 0), (0.012, 0.012, 0.012), HANDLE_RGBA).box(
        (0, 0.012 + SWITCH_ROD / 2, 0), (0.006, SWITCH_ROD / 2, 0.006), HANDLE_RGBA)
    led = _Link(p).sphere((0, 0, 0), 0.016, OFF_RGBA)
    bulb = _Link(p).sphere((0, 0, 0), 0.035, OFF_RGBA)

    # name: (link, parent index, position in parent frame, joint type, axis)
    prismatic, fixed = p.JOINT_PRISMATIC, p.JOINT_FIXED
    links = [
        ("shelf", shelf, 0, (sx, SHELF_Y, TABLE_TOP_Z), fixed, (0, 0, 1)),
        ("drawer", drawer, 0, (dx, *DRAWER_ORIGIN), prismatic, (0, -1, 0)),
        ("drawer_handle", drawer_handle, 2, (0, DRAWER_HANDLE_OFFSET, 0.05), fixed, (0, 0, 1)),
        ("slider", slider, 0, (sx + 0.17, -0.025 + CABINET_Y, 0.52), prismatic, (-1, 0, 0)),
        ("slider_handle", slider_handle, 4, (-0.10, -0.02, 0.012), fixed, (0, 0, 1)),
        ("button", button, 0, (bx, -0.12, 0.455), prismatic, (0, 0, -1)),
        ("switch", switch, 0, (swx, SWITCH_KNOB[0], SWITCH_KNOB[1]), prismatic, SWITCH_AXIS),
        ("led", led, 0, (bx, 0.104 + CABINET_Y, 0.63), fixed, (0, 0, 1)),
        ("lightbulb", bulb, 0, (swx, SHELF_Y, 0.615), fixed, (0, 0, 1)),
    ]
    assert [name for name, *_ in links] == list(DESK_LINKS)
    masses = {"drawer": 1.0, "slider": 1.0, "button": 0.1, "switch": 0.1}
    # PyBullet mis-addresses link visuals when a link has none, so a hidden part gets a 1 mm speck
    # where the static view cannot see it: below the floor if there is one, else under the table top.
    def speck(name: str, under_table: tuple):
        return None if name in visible else (0, 0, -5) if "floor" in visible else under_table
    base_col, base_vis = base.shapes(speck("desk", (0, 0, 0.3)))
    made = [link.shapes(speck(name, (0, 0, -0.1))) for name, link, *_ in links]
    desk = p.createMultiBody(
        baseMass=0, baseCollisionShapeIndex=base_col, baseVisualShapeIndex=base_vis, basePosition=[0, 0, 0],
        linkMasses=[masses.get(name, 0.01) for name, *_ in links],
        linkCollisionShapeIndices=[c for c, _ in made],
        linkVisualShapeIndices=[v for _, v in made],
        linkPositions=[list(pos) for *_, pos, _, _ in links],
        linkOrientations=[[0, 0, 0, 1]] * len(links),
        linkInertialFramePositions=[[0, 0, 0]] * len(links),
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * len(links),
        linkParentIndices=[parent for _, _, parent, *_ in links],
        linkJointTypes=[jt for *_, jt, _ in links],
        linkJointAxis=[list(ax) for *_, ax in links],
    )
    for index, (name, link, *_rest) in [(-1, ("desk", base))] + list(enumerate(links)):
        if link.texture is not None and name in visible:
            tex = p.loadTexture(str(texture_file(link.texture)))
            p.changeVisualShape(desk, index, textureUniqueId=tex)
    for j in range(len(links)):
        p.changeDynamics(desk, j, lateralFriction=0.7, jointDamping=0.0)
        p.setJointMotorControl2(desk, j, p.VELOCITY_CONTROL, targetVelocity=0, force=JOINT_FRICTION_FORCE)
    # the button is sprung: a weak position motor pulls it back up when the robot lets go
    p.setJointMotorControl2(desk, DESK_LINKS["button"], p.POSITION_CONTROL, targetPosition=0.0,
                            force=BUTTON_SPRING_FORCE, maxVelocity=0.1)
    p.changeDynamics(desk, -1, lateralFriction=0.7)
    limits = {"drawer": scene.drawer_range, "slider": scene.slider_range, "button": BUTTON_RANGE,
              "switch": SWITCH_RANGE}
    for name, upper in limits.items():
        p.changeDynamics(desk, DESK_LINKS[name], jointLowerLimit=0.0, jointUpperLimit=upper)

    blocks = {}
    for color in COLORS if "blocks" in visible else ():
        half = [s / 2 for s in scene.block_extent(color)]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=BLOCK_RGBA[color])
        uid = p.createMultiBody(baseMass=1.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                                basePosition=[0, 0, 1.0 + len(blocks)])
        p.changeDynamics(uid, -1, lateralFriction=0.7, spinningFriction=0.001, rollingFriction=0.0001)
        blocks[color] = uid
    return DeskHandles(desk=desk, blocks=blocks, plane=plane, scene=scene)


def drawer_box(scene: SceneSpec, drawer_q: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Inner walls (x range, y range) of the drawer's front half at opening ``drawer_q``: the half a
    robot can reach into when the drawer is open."""
    y0 = DRAWER_ORIGIN[0] - drawer_q
    return (scene.drawer_x - 0.14, scene.drawer_x + 0.14), (y0 - 0.15, y0 + 0.0)


def add_distractors(client, distractors) -> list[int]:
    """Bodies for a visual shift's distractors (``sim.shift_spec``: box or cylinder, size, rgba, table
    position, yaw), standing on the table top; returns their ids. They take part in the physics (the
    robot can push them) but not in the oracle's contacts (DeskWorld leaves them out)."""
    p = client
    uids = []
    for d in distractors:
        if d["shape"] == "box":
            half = [v / 2 for v in d["size"]]
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half)
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(d["rgba"]))
            height = d["size"][2]
        else:
            r, height = d["size"]
            col = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=height)
            vis = p.createVisualShape(p.GEOM_CYLINDER, radius=r, length=height, rgbaColor=list(d["rgba"]))
        pos, quat = distractor_pose(d)
        uid = p.createMultiBody(baseMass=0.3, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                                basePosition=pos, baseOrientation=quat)
        p.changeDynamics(uid, -1, lateralFriction=0.7)
        uids.append(uid)
    return uids


def distractor_pose(d) -> tuple[list[float], list[float]]:
    """(position, quaternion) of a distractor standing on the table at its (x, y) and yaw."""
    import math

    height = d["size"][2] if d["shape"] == "box" else d["size"][1]
    pos = [float(d["position"][0]), float(d["position"][1]), TABLE_TOP_Z + height / 2 + 1e-4]
    yaw = math.radians(float(d.get("yaw", 0.0)))
    return pos, [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
