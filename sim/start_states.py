"""Start states: CALVIN's 192 symbolic start states, and random resets with blocks on valid surfaces.

Both produce a scene_obs vector for a scene; the robot starts at the neutral pose
(``neutral_robot_obs``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from sim import state as S
from sim.desk import DRAWER_FLOOR_Z, SHELF_TOP_Z, SHELF_Y, SWITCH_RANGE, TABLE_TOP_Z, drawer_box
from sim.scene_spec import COLORS, SceneSpec

BLOCK_PLACES = ("table", "slider_left", "slider_right")
SYMBOLIC_YAW = (np.pi / 2 - np.pi / 8, np.pi / 2 + np.pi / 8)
RANDOM_SURFACES = ("table", "slider_left", "slider_right", "drawer")
COMPARTMENT_HALF_WIDTH = 0.145  # usable half width (x) of a shelf compartment
COMPARTMENT_HALF_DEPTH = 0.058  # usable half depth (y)


@dataclass(frozen=True)
class SymbolicState:
    led: int
    lightbulb: int
    slider: str  # "left" | "right"
    drawer: str  # "open" | "closed"
    blocks: tuple[tuple[str, str], ...]  # ((colour, place), ...) in COLORS order

    @property
    def name(self) -> str:
        blocks = "-".join(f"{c}_{p}" for c, p in self.blocks)
        return f"led{self.led}-bulb{self.lightbulb}-slider_{self.slider}-drawer_{self.drawer}-{blocks}"


def _valid_placements() -> list[tuple[str, ...]]:
    out = []
    for places in itertools.product(BLOCK_PLACES, repeat=len(COLORS)):
        on_table = places.count("table")
        if on_table in (1, 2) and places.count("slider_left") <= 1 and places.count("slider_right") <= 1:
            out.append(places)
    return out


SYMBOLIC_STATES: tuple[SymbolicState, ...] = tuple(
    SymbolicState(led, bulb, slider, drawer, tuple(zip(COLORS, places)))
    for led, bulb, slider, drawer in itertools.product((0, 1), (0, 1), ("left", "right"), ("open", "closed"))
    for places in _valid_placements()
)
assert len(SYMBOLIC_STATES) == 192
_BY_NAME = {s.name: i for i, s in enumerate(SYMBOLIC_STATES)}


def symbolic_state(key: int | str) -> SymbolicState:
    """A symbolic start state by index (0..191) or by name (see SymbolicState.name)."""
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        if 0 <= int(key) < len(SYMBOLIC_STATES):
            return SYMBOLIC_STATES[int(key)]
        raise ValueError(f"unknown symbolic state {key!r}; valid: an index 0..{len(SYMBOLIC_STATES) - 1} or a name "
                         f"like {SYMBOLIC_STATES[0].name!r}")
    if isinstance(key, str) and key in _BY_NAME:
        return SYMBOLIC_STATES[_BY_NAME[key]]
    raise ValueError(f"unknown symbolic state {key!r}; valid: an index 0..{len(SYMBOLIC_STATES) - 1} or a name "
                     f"like {SYMBOLIC_STATES[0].name!r}")


def _block_z(scene: SceneSpec, color: str, surface_z: float) -> float:
    return surface_z + scene.block_extent(color)[2] / 2 + 1e-4


def symbolic_scene_obs(scene: SceneSpec, key: int | str, rng: np.random.Generator) -> np.ndarray:
    """scene_obs of a symbolic state in ``scene``: table slots shuffled, yaw near pi/2 (CALVIN's reset)."""
    st = symbolic_state(key)
    obs = np.zeros(S.SCENE_OBS_DIM)
    obs[S.SLIDER] = scene.slider_range if st.slider == "left" else 0.0
    obs[S.DRAWER] = scene.drawer_range if st.drawer == "open" else 0.0
    obs[S.SWITCH] = SWITCH_RANGE if st.lightbulb else 0.0
    obs[S.LIGHTBULB] = st.lightbulb
    obs[S.LED] = st.led
    slots = [scene.table_slots[i] for i in rng.permutation(2)]
    left, right = scene.slider_compartments()
    for color, place in st.blocks:
        if place == "table":
            (x, y), z = slots.pop(0), _block_z(scene, color, TABLE_TOP_Z)
        else:
            x, y, z = (left if place == "slider_left" else right), SHELF_Y, _block_z(scene, color, SHELF_TOP_Z)
        obs[S.block_slice(color)] = [x, y, z, 0.0, 0.0, rng.uniform(*SYMBOLIC_YAW)]
    return obs


def _footprint_radius(scene: SceneSpec, color: str) -> float:
    sx, sy, _ = scene.block_extent(color)
    return float(np.hypot(sx, sy) / 2)


def surface_box(scene: SceneSpec, surface: str,
                drawer_q: float) -> tuple[tuple[float, float], tuple[float, float], float]:
    """(x range, y range, surface z) of ``surface``: the table's box for block centres, the inner walls of
    a compartment or the drawer (a block must keep its footprint radius from those)."""
    if surface == "table":
        return (*scene.table_box, TABLE_TOP_Z)
    if surface == "drawer":
        return (*drawer_box(scene, drawer_q), DRAWER_FLOOR_Z)
    if surface in ("slider_left", "slider_right"):
        cx = scene.slider_compartments()[0 if surface == "slider_left" else 1]
        return ((cx - COMPARTMENT_HALF_WIDTH, cx + COMPARTMENT_HALF_WIDTH),
                (SHELF_Y - COMPARTMENT_HALF_DEPTH, SHELF_Y + COMPARTMENT_HALF_DEPTH), SHELF_TOP_Z)
    raise ValueError(f"unknown surface {surface!r}; choose one of: {', '.join(RANDOM_SURFACES)}")


def random_scene_obs(scene: SceneSpec, rng: np.random.Generator, surface_weights: dict[str, float] | None = None,
                     max_tries: int = 1000) -> np.ndarray:
    """A random scene: doors, switch and LED at random, each block on a random surface at a random
    position and yaw, retried until no two blocks touch (CALVIN's random reset). Surfaces are
    equally likely unless ``surface_weights`` (surface -> weight) says otherwise."""
    if surface_weights is None:
        probs = np.full(len(RANDOM_SURFACES), 1.0 / len(RANDOM_SURFACES))
    else:
        bad = sorted(set(surface_weights) - set(RANDOM_SURFACES))
        if bad:
            raise ValueError(f"unknown surface(s) {bad}; choose from: {', '.join(RANDOM_SURFACES)}")
        probs = np.array([float(surface_weights.get(s, 0.0)) for s in RANDOM_SURFACES])
        probs = probs / probs.sum()
    obs = np.zeros(S.SCENE_OBS_DIM)
    obs[S.SLIDER] = rng.uniform(0, scene.slider_range)
    obs[S.DRAWER] = rng.uniform(0, scene.drawer_range)
    bulb = int(rng.integers(2))
    obs[S.SWITCH] = SWITCH_RANGE if bulb else 0.0
    obs[S.LIGHTBULB] = bulb
    obs[S.LED] = int(rng.integers(2))
    for _ in range(max_tries):
        placed = []
        for color in COLORS:
            surface = RANDOM_SURFACES[rng.choice(len(RANDOM_SURFACES), p=probs)]
            (x0, x1), (y0, y1), z = surface_box(scene, surface, obs[S.DRAWER])
            r = _footprint_radius(scene, color)
            if surface != "table":  # keep the whole block inside the compartment or drawer
                x0, x1, y0, y1 = x0 + r, x1 - r, y0 + r, y1 - r
            pose = [rng.uniform(x0, x1), rng.uniform(y0, y1), _block_z(scene, color, z), 0.0, 0.0,
                    rng.uniform(-np.pi, np.pi)]
            placed.append((color, pose, r))
        if all(np.hypot(a[1][0] - b[1][0], a[1][1] - b[1][1]) > a[2] + b[2] + 0.005
               for a, b in itertools.combinations(placed, 2)):
            for color, pose, _ in placed:
                obs[S.block_slice(color)] = pose
            return obs
    raise RuntimeError(f"could not place the blocks apart in {max_tries} tries for scene {scene.name}")
