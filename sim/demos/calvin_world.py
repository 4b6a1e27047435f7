"""calvin_env's play table behind the world interface that sim.demos.play drives (DeskWorld's).

    from sim.demos.calvin_world import CalvinWorld
    world = CalvinWorld("D")              # needs calvin_env (see sim.calvin)
    world.geometry.drawer_bar(q)          # what the experts reach for, probed in the loaded meshes

The experts of sim.demos.calvin_experts need the table's geometry: where the drawer's bar, the
sliding door's knob, the button and the switch are, how high the table top, the shelf and the
drawer floor lie. Nothing of it is copied by hand: ``CalvinGeometry`` reads it from calvin_env's
loaded scene, by casting rays at each link's collision shapes (pybullet's ``rayTestBatch``) with
every joint at zero and the blocks out of the way, and from the scene config's surfaces; a joint's
motion moves its feature along the joint's axis in the world, as pybullet reports it.

The world steps the physics itself, as calvin_env's ``step`` does, but renders only when asked, so
an expert's unrecorded trial runs at physics speed. Its judge is CALVIN's own task oracle.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim import state as S
from sim.calvin import COLORS, CalvinEnv, to_calvin, to_ours
from sim.world import PhysicsBlowUp

# CALVIN's table links -> the surface names our experts and oracle use
LINK_SURFACE = {"base_link": "table", "plank_link": "slider_shelf", "drawer_link": "drawer",
                "slide_link": "slider_door", "button_link": "button", "switch_link": "switch",
                "led_link": "led", "light_link": "lightbulb"}
JOINTS = {"slider": "base__slide", "drawer": "base__drawer", "button": "base__button", "switch": "base__switch"}
PROBE_STEP = 0.005  # m between probe rays
FAR = np.array([0.0, 0.0, -5.0])
SHELF_YAW = 0.1  # rad: how far a block on the shelf turns from square
DOOR_AT_END = 0.5  # how often a random start has the sliding door at one of its ends
HAND_HALF_LENGTH = 0.11  # m: half the Panda hand's length along its fingers' closing axis, with a little room


@dataclass(eq=False)
class CalvinState:
    """One instant, as the experts read it (our contact names) and as CALVIN's oracle reads it (info)."""

    robot_obs: np.ndarray
    scene_obs: np.ndarray
    contacts: dict[str, frozenset[str]]
    info: dict = field(repr=False)


@dataclass(frozen=True)
class Box:
    lo: np.ndarray
    hi: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        return (self.lo + self.hi) / 2

    def moved(self, d: np.ndarray) -> "Box":
        return Box(self.lo + d, self.hi + d)


class CalvinGeometry:
    """The parts of one CALVIN table that the experts need, read from the loaded scene (all joints at zero)."""

    def __init__(self, world: "CalvinWorld") -> None:
        e = world.e
        self.p, self.cid, self.table = e.p, e.cid, e.scene.fixed_objects[0].uid
        p, cid, t = self.p, self.cid, self.table
        self.links = {p.getJointInfo(t, j, physicsClientId=cid)[12].decode(): j
                      for j in range(p.getNumJoints(t, physicsClientId=cid))}
        self.links["base_link"] = -1
        self.limits, self.axes = {}, {}
        for key, joint in JOINTS.items():
            j = next(i for i in range(p.getNumJoints(t, physicsClientId=cid))
                     if p.getJointInfo(t, i, physicsClientId=cid)[1].decode() == joint)
            info = p.getJointInfo(t, j, physicsClientId=cid)
            self.limits[key] = (float(info[8]), float(info[9]))
            self.axes[key] = self._world_axis(j, info)
        cfg = world.env.scene_cfg.surfaces
        self.surfaces = {k: Box(np.asarray(v[0], float), np.asarray(v[1], float)) for k, v in cfg.items()}
        saved = world.scene_obs()
        world.set_state(None, self._probe_obs(saved))
        try:
            self._probe()
        finally:
            world.set_state(None, saved)

    # ----------------------------------------------------------------- probing
    def _world_axis(self, j: int, info) -> np.ndarray:
        p = self.p
        # the joint axis is given in the joint (child link) frame
        orn = p.getLinkState(self.table, j, physicsClientId=self.cid)[5]
        r = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        a = r @ np.asarray(info[13], float)
        return a / np.linalg.norm(a)

    @staticmethod
    def _probe_obs(saved: np.ndarray) -> np.ndarray:
        obs = np.zeros(S.SCENE_OBS_DIM)
        for i, color in enumerate(COLORS):
            obs[S.block_slice(color)] = [FAR[0] + 0.3 * i, FAR[1], FAR[2], 0, 0, 0]
        return obs

    def _rays(self, frm: np.ndarray, to: np.ndarray, link: str) -> np.ndarray:
        """Hit points of rays from ``frm`` to ``to`` (n x 3) on ``link`` of the table; NaN where none."""
        out = np.full(frm.shape, np.nan)
        want = self.links[link]
        for start in range(0, len(frm), 4096):
            res = self.p.rayTestBatch(frm[start:start + 4096].tolist(), to[start:start + 4096].tolist(),
                                      physicsClientId=self.cid)
            for i, r in enumerate(res):
                if r[0] == self.table and r[1] == want:
                    out[start + i] = r[3]
        return out

    def aabb(self, link: str) -> Box:
        lo, hi = self.p.getAABB(self.table, self.links[link], physicsClientId=self.cid)
        return Box(np.asarray(lo, float), np.asarray(hi, float))

    def _front_protrusion(self, link: str, depth: float) -> Box:
        """The part of ``link`` that sticks out toward the robot (-y) by ``depth`` beyond the rest."""
        box = self.aabb(link)
        xs = np.arange(box.lo[0], box.hi[0], PROBE_STEP)
        zs = np.arange(box.lo[2], box.hi[2], PROBE_STEP)
        gx, gz = np.meshgrid(xs, zs)
        frm = np.stack([gx.ravel(), np.full(gx.size, box.lo[1] - 0.1), gz.ravel()], 1)
        hits = self._rays(frm, frm + [0, box.hi[1] - box.lo[1] + 0.2, 0], link)
        y = hits[:, 1]
        ok = ~np.isnan(y)
        if not ok.any():
            raise RuntimeError(f"no ray hit the {link} of this calvin_env table")
        front = ok & (y < np.nanmin(y) + depth)
        pts = frm[front]
        return Box(np.array([pts[:, 0].min(), np.nanmin(y), pts[:, 2].min()]),
                   np.array([pts[:, 0].max(), np.nanmin(y) + depth, pts[:, 2].max()]))

    def _top(self, link: str, x: float, y: float) -> float:
        frm = np.array([[x, y, 1.5]])
        z = self._rays(frm, frm - [0, 0, 1.5], link)[0, 2]
        if np.isnan(z):
            raise RuntimeError(f"no ray from above hit the {link} of this calvin_env table at ({x:.3f}, {y:.3f})")
        return float(z)

    def _probe(self) -> None:
        # the drawer's bar: the front protrusion of the drawer; behind it a gap, then the drawer front.
        # Rays from above over a grid across the bar's width: per row of y, the highest hit
        bar = self._front_protrusion("drawer_link", 0.03)
        xs = np.linspace(bar.lo[0] + 0.02, bar.hi[0] - 0.02, 9)
        ys = bar.lo[1] + np.arange(80) * PROBE_STEP / 2
        gx, gy = np.meshgrid(xs, ys)
        frm = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 1.5)], 1)
        tops = self._rays(frm, frm * [1, 1, 0], "drawer_link")[:, 2].reshape(gy.shape)
        hit = (~np.isnan(tops)).sum(1) >= 3  # rows most of the bar's width hits
        first_gap = int(np.argmin(hit)) if hit[0] and not hit.all() else len(ys)
        after = np.nonzero(hit[first_gap:])[0]
        if first_gap == len(ys) or not len(after):
            raise RuntimeError("the drawer's bar of this calvin_env table has no gap behind it where a finger fits")
        back = ys[first_gap - 1]
        self.bar = Box(bar.lo.copy(), np.array([bar.hi[0], back, float(np.nanmax(tops[:first_gap]))]))
        self.drawer_front_y = float(ys[first_gap + after[0]])
        # the drawer's floor, seen from above through the open drawer (its inside, front half)
        drawer = self.aabb("drawer_link")
        self.drawer_box = drawer
        # the sliding door's knob
        self.knob = self._front_protrusion("slide_link", 0.015)
        self.door = self.aabb("slide_link")
        self.switch_bar = self._front_protrusion("switch_link", 0.02)
        # the button's top and the switch lever
        self.button = self.aabb("button_link")
        self.button_top = self._top("button_link", *self.button.centre[:2])
        self.switch = self.aabb("switch_link")
        # heights of the surfaces blocks stand on
        tb = self.surfaces["table"]
        self.table_z = self._top("base_link", *tb.centre[:2])
        shelf = self.surfaces["slider_left"]
        self.shelf_z = self._top("plank_link", *shelf.centre[:2])
        plank = self.aabb("plank_link")
        self.shelf_span = (float(plank.lo[0]), float(plank.hi[0]))  # x between the cabinet's side walls
        self.drawer_floor_z = self._drawer_floor()

    def _drawer_floor(self) -> float:
        """The drawer's floor height: probed from above through the drawer pulled fully out."""
        p, cid, t = self.p, self.cid, self.table
        j = self.links["drawer_link"]
        q = self.limits["drawer"][1]
        p.resetJointState(t, j, q, physicsClientId=cid)
        try:
            box = self.aabb("drawer_link")
            x = box.centre[0]
            y = box.lo[1] + 0.12  # behind the front panel and the bar
            return self._top("drawer_link", x, y)
        finally:
            p.resetJointState(t, j, 0.0, physicsClientId=cid)

    # ----------------------------------------------------------------- features at a joint state
    def moved(self, box: Box, key: str, q: float) -> Box:
        return box.moved(self.axes[key] * q)

    def drawer_bar(self, q: float) -> Box:
        return self.moved(self.bar, "drawer", q)

    def door_knob(self, q: float) -> Box:
        return self.moved(self.knob, "slider", q)

    def door_span(self, q: float) -> tuple[float, float]:
        """x range the sliding door covers at joint state ``q``."""
        b = self.moved(self.door, "slider", q)
        return float(b.lo[0]), float(b.hi[0])

    def drawer_inside(self, q: float) -> Box:
        """Where a block can stand in the drawer at joint state ``q`` (the part out from under the table)."""
        b = self.moved(self.drawer_box, "drawer", q)
        front = self.drawer_front_y + self.axes["drawer"][1] * q
        lo = np.array([b.lo[0] + 0.05, front + 0.035, self.drawer_floor_z])
        hi = np.array([b.hi[0] - 0.05, min(b.hi[1] - 0.03, self.table_front_y() - 0.02), self.drawer_floor_z])
        return Box(lo, hi)

    def table_front_y(self) -> float:
        """The table top's front edge (y), probed above the drawer."""
        if not hasattr(self, "_front_y"):
            x = self.drawer_box.centre[0] + 0.1
            ys = np.arange(-0.45, 0.0, PROBE_STEP / 2)
            frm = np.stack([np.full(len(ys), x), ys, np.full(len(ys), 1.5)], 1)
            hits = self._rays(frm, frm - [0, 0, 1.5], "base_link")[:, 2]
            top = np.abs(hits - self.table_z) < 0.01
            self._front_y = float(ys[np.argmax(top)])
        return self._front_y


def hand_band(g: "CalvinGeometry", door_q: float, x0: float, x1: float) -> tuple[float, float]:
    """The part of [x0, x1] on the shelf where a hand pointing down clears the side walls and the door."""
    lo, hi = max(x0, g.shelf_span[0] + HAND_HALF_LENGTH), min(x1, g.shelf_span[1] - HAND_HALF_LENGTH)
    d0, d1 = g.door_span(door_q)
    if d1 + HAND_HALF_LENGTH > lo and d0 - HAND_HALF_LENGTH < hi:  # the door's reach overlaps: keep the larger side
        left = (lo, min(hi, d0 - HAND_HALF_LENGTH))
        right = (max(lo, d1 + HAND_HALF_LENGTH), hi)
        lo, hi = max((left, right), key=lambda b: b[1] - b[0])
    return lo, hi


def random_scene_obs(world: "CalvinWorld", rng: np.random.Generator, surface_weights: dict[str, float] | None = None,
                     max_tries: int = 1000) -> np.ndarray:
    """A random CALVIN scene: door and drawer anywhere in their range, switch (with its bulb) and LED at
    random, each block on a random surface (the table, a shelf compartment or, when it is open, the
    drawer) at a random position and yaw, retried until no two blocks are close."""
    g = world.geometry
    surfaces = ("table", "slider_left", "slider_right", "drawer")
    weights = surface_weights or {s: 1.0 for s in surfaces}
    bad = sorted(set(weights) - set(surfaces))
    if bad:
        raise ValueError(f"unknown surface(s) {bad}; choose from: {', '.join(surfaces)}")
    obs = np.zeros(S.SCENE_OBS_DIM)
    lo, hi = g.limits["slider"]
    # the door is at one of its ends half the time (CALVIN starts it at one): only then is there room on
    # the shelf beside it for a hand pointing down
    end = rng.random() < DOOR_AT_END
    obs[S.SLIDER] = (rng.choice([lo + rng.uniform(0, 0.01), hi - rng.uniform(0, 0.01)]) if end else rng.uniform(lo, hi))
    obs[S.DRAWER] = rng.uniform(*g.limits["drawer"])
    bulb = int(rng.integers(2))
    obs[S.SWITCH] = g.limits["switch"][1] if bulb else 0.0
    obs[S.LIGHTBULB] = bulb
    obs[S.LED] = int(rng.integers(2))
    probs = np.array([float(weights.get(s, 0.0)) for s in surfaces])
    if obs[S.DRAWER] < 0.15:
        probs[3] = 0.0
    probs = probs / probs.sum()
    boxes = {"table": g.surfaces["table"], "slider_left": g.surfaces["slider_left"],
             "slider_right": g.surfaces["slider_right"], "drawer": g.drawer_inside(obs[S.DRAWER])}
    z = {"table": g.table_z, "slider_left": g.shelf_z, "slider_right": g.shelf_z, "drawer": g.drawer_floor_z}
    for _ in range(max_tries):
        placed = []
        for color in COLORS:
            surface = surfaces[rng.choice(len(surfaces), p=probs)]
            b = boxes[surface]
            size = world.block_size(color)
            r = 0.5 * float(np.hypot(size[0], size[1]))
            x0, x1, y0, y1 = b.lo[0], b.hi[0], b.lo[1], b.hi[1]
            if surface != "table":  # keep the whole block inside the compartment or drawer
                x0, x1, y0, y1 = x0 + r, x1 - r, y0 + min(r, (y1 - y0) / 2 - 0.001), y1 - min(r, (y1 - y0) / 2 - 0.001)
            if surface.startswith("slider"):
                # the compartments are 7 cm deep: a block stands square in them, its long side along x
                # (CALVIN's shelf starts look so too), which is also the only way a hand pointing down
                # fits between the back wall and the door
                turns = (0, 1, 2, 3) if size[0] - size[1] < 0.005 else (0, 2)
                yaw = float(rng.choice(turns)) * np.pi / 2 + rng.uniform(-SHELF_YAW, SHELF_YAW)
                r = 0.5 * float(size[0])
                y0 = y1 = 0.5 * (b.lo[1] + b.hi[1])
                # where the hand (21 cm along its fingers) can come down: between the cabinet's side walls and
                # the door; a compartment with no such room (the door over it) keeps its block behind the door
                lo, hi = hand_band(g, obs[S.SLIDER], x0, x1)
                if lo <= hi:
                    x0, x1 = lo, hi
            else:
                yaw = rng.uniform(-np.pi, np.pi)
            pose = [rng.uniform(x0, x1), rng.uniform(y0, y1), z[surface] + size[2] / 2 + 0.001, 0.0, 0.0,
                    float((yaw + np.pi) % (2 * np.pi) - np.pi)]
            placed.append((pose, r))
        if all(np.hypot(a[0][0] - b[0][0], a[0][1] - b[0][1]) > a[1] + b[1] + 0.01
               for i, a in enumerate(placed) for b in placed[i + 1:]):
            for color, (pose, _) in zip(COLORS, placed):
                obs[S.block_slice(color)] = pose
            return obs
    raise RuntimeError(f"could not place the blocks apart in {max_tries} tries in calvin_env scene {world.name}")


# The Panda hand of CALVIN's robot around its TCP, in the hand's frame (u: the fingers' closing axis,
# v: across it, z: up), measured from its links' boxes: (centre, half extents) of each box.
PALM = (((0.0, 0.0, 0.12), (0.106, 0.037, 0.05)), )  # palm
HAND_OPEN = (*PALM,
             ((0.056, 0.0, 0.0365), (0.017, 0.016, 0.0485)), ((-0.056, 0.0, 0.0365), (0.017, 0.016, 0.0485)))
HAND_CLOSED = (*PALM, ((0.0, 0.0, 0.0365), (0.032, 0.016, 0.0485)))
HAND_PARK = (0.0, 0.0, -10.0)


class HandProxy:
    """Collision-only copies of the open and the closed hand, parked under the floor between queries."""

    def __init__(self, p, cid) -> None:
        self.p, self.cid = p, cid
        self.bodies = {}
        for name, boxes in (("open", HAND_OPEN), ("closed", HAND_CLOSED)):
            shape = p.createCollisionShapeArray([p.GEOM_BOX] * len(boxes), halfExtents=[b[1] for b in boxes],
                                                collisionFramePositions=[b[0] for b in boxes], physicsClientId=cid)
            self.bodies[name] = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape, basePosition=HAND_PARK,
                                                  physicsClientId=cid)

    def clear(self, pos, yaw: float, others: list[int], *, open_: bool = True, margin: float = 0.0) -> bool:
        """Whether the hand at TCP ``pos`` and ``yaw`` (pointing down) keeps ``margin`` from every body in ``others``."""  # noqa: E501
        p, body = self.p, self.bodies["open" if open_ else "closed"]
        # the hand frame: u along the fingers' closing axis (-sin yaw, cos yaw), z up
        orn = p.getQuaternionFromEuler([0.0, 0.0, yaw + np.pi / 2])
        p.resetBasePositionAndOrientation(body, list(map(float, pos)), orn, physicsClientId=self.cid)
        try:
            return not any(p.getClosestPoints(body, other, margin, physicsClientId=self.cid) for other in others)
        finally:
            p.resetBasePositionAndOrientation(body, HAND_PARK, [0, 0, 0, 1], physicsClientId=self.cid)


class CalvinWorld:
    """A calvin_env scene (A-D) with DeskWorld's interface: state in and out, absolute and relative
    steps, contacts by our names, renders on request; its judge is CALVIN's task oracle."""

    def __init__(self, scene: str = "D", *, segmentation: bool = False) -> None:
        self.env = CalvinEnv(scene, action_mode="mixed", segmentation=segmentation)
        self.e = self.env.env
        self.p, self.cid = self.e.p, self.e.cid
        self.name = scene
        self.scene = _SceneName(f"calvin_scene_{scene}")  # CALVIN's own name (sim.dataset reads it as the letter)
        self._uid_name = {obj.uid: obj.name.split("_")[1] + "_block" for obj in self.e.scene.movable_objects}
        self._block_uid = {obj.name.split("_")[1]: obj.uid for obj in self.e.scene.movable_objects}
        t = self.e.scene.fixed_objects[0].uid
        self._table = t
        self._link_surface = {-1: "table"}
        for j in range(self.p.getNumJoints(t, physicsClientId=self.cid)):
            link = self.p.getJointInfo(t, j, physicsClientId=self.cid)[12].decode()
            self._link_surface[j] = LINK_SURFACE.get(link, "desk")
        self._robot = self.e.robot.robot_uid
        self.e.robot.reset(None)
        self.p.stepSimulation(physicsClientId=self.cid)
        self.neutral_robot_obs = self.robot_obs()
        self._frame = None
        self._steps = 0
        self.geometry = CalvinGeometry(self)
        self._hand = HandProxy(self.p, self.cid)

    def hand_clear(self, pos, yaw: float, *, open_: bool = True, ignore: tuple[str, ...] = (),
                   margin: float = 0.0) -> bool:
        """Whether the hand at ``pos``/``yaw`` keeps clear of the table and every block not in ``ignore``."""
        others = [self._table] + [uid for c, uid in self._block_uid.items() if c not in ignore]
        return self._hand.clear(pos, yaw, others, open_=open_, margin=margin)

    # ----------------------------------------------------------------- state
    def robot_obs(self) -> np.ndarray:
        return np.asarray(self.e.robot.get_observation()[0], np.float64)

    def scene_obs(self) -> np.ndarray:
        """In our order of the blocks (red, blue, pink), whatever the scene config's."""
        return to_ours(self.e.scene.get_obs(), self.env.perm)

    def set_state(self, robot_obs, scene_obs) -> None:
        """Put the scene (and the robot, None for its initial pose) in a stored state."""
        self.e.scene.reset(None if scene_obs is None else to_calvin(scene_obs, self.env.perm))
        self.e.robot.reset(None if robot_obs is None else np.asarray(robot_obs, float))
        self.p.stepSimulation(physicsClientId=self.cid)
        self._steps += 1

    def step(self, action, mode: str = "relative") -> None:
        a = np.asarray(action, dtype=float)
        if a.shape != (7,) or not np.isfinite(a).all():
            raise ValueError(f"an action is 7 finite numbers (xyz, euler xyz, gripper), got {action!r}")
        if mode not in ("absolute", "relative"):
            raise ValueError(f"unknown action mode {mode!r}; choose one of: absolute, relative")
        a = a.copy()
        a[6] = 1.0 if a[6] >= 0 else -1.0
        self.e.robot.apply_action(a if mode == "relative" else {"type": "cartesian_abs", "action": a})
        for _ in range(self.e.action_repeat):
            self.p.stepSimulation(physicsClientId=self.cid)
        self.e.scene.step()
        self._steps += 1
        if not (np.isfinite(self.robot_obs()).all() and np.isfinite(self.scene_obs()).all()):
            raise PhysicsBlowUp("calvin_env's state is not finite")

    def contact_names(self, uid: int) -> frozenset[str]:
        names = set()
        for c in self.p.getContactPoints(bodyA=uid, physicsClientId=self.cid):
            other = c[2]
            if other == self._robot:
                names.add("robot")
            elif other == self._table:
                names.add(self._link_surface.get(c[4], "desk"))
            elif other in self._uid_name:
                names.add(self._uid_name[other])
            else:
                names.add("floor")
        return frozenset(names)

    def snapshot(self) -> CalvinState:
        return CalvinState(self.robot_obs(), self.scene_obs(),
                           {c: self.contact_names(uid) for c, uid in self._block_uid.items()}, self.e.get_info())

    def judge(self, task: str, start: CalvinState, end: CalvinState) -> bool:
        """CALVIN's own oracle: whether ``task`` was done between the two instants."""
        return task in self.env.tasks.get_task_info_for_set(start.info, end.info, {task})

    def completed(self, start: CalvinState, end: CalvinState) -> list[str]:
        return sorted(self.env.tasks.get_task_info(start.info, end.info))

    def block_uid(self, color: str) -> int:
        return self._block_uid[color]

    def block_size(self, color: str) -> np.ndarray:
        """The block's box (length, width, height) in its own frame, as pybullet has it (scaled)."""
        shape = self.p.getCollisionShapeData(self._block_uid[color], -1, physicsClientId=self.cid)[0]
        return np.asarray(shape[3], float)

    def random_scene_obs(self, rng: np.random.Generator, surface_weights: dict[str, float] | None = None) -> np.ndarray:
        return random_scene_obs(self, rng, surface_weights)

    @property
    def planner(self):
        from sim.demos import calvin_experts

        return calvin_experts

    # ----------------------------------------------------------------- cameras
    def _render(self):
        if self._frame is None or self._frame[0] != self._steps:
            rgb, depth = self.e.get_camera_obs()
            self._frame = (self._steps, rgb, depth)
        return self._frame[1], self._frame[2]

    def render_static(self, *, depth: bool = False, segmentation: bool = False, **_) -> dict[str, np.ndarray]:
        return self._view("static", depth, segmentation)

    def render_gripper(self, *, depth: bool = False, segmentation: bool = False, **_) -> dict[str, np.ndarray]:
        return self._view("gripper", depth, segmentation)

    def _view(self, view: str, depth: bool, segmentation: bool) -> dict[str, np.ndarray]:
        rgb, dep = self._render()
        out = {"rgb": np.asarray(rgb[f"rgb_{view}"], np.uint8)}
        if depth:
            out["depth"] = np.asarray(dep[f"depth_{view}"], np.float32)
        if segmentation:  # our part ids, from the same render calls (sim.calvin's segmentation keeper)
            if not self.env.segmentation:
                raise ValueError("this CalvinWorld renders no segmentation: make it with segmentation=True")
            out["seg"] = self.env.part_mask(out["rgb"])
        return out

    def close(self) -> None:
        self.env.close()


@dataclass(frozen=True)
class _SceneName:
    name: str
