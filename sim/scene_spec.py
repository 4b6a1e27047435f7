"""Scenes as data: what makes CALVIN's scenes A, B, C and D differ, loaded from JSON files.

A scene file (``sim/scenes/<name>.json``, or any folder listed in $SIM_SCENE_PATH, or a path to
a .json file) gives the x positions of the button/LED, switch/lightbulb, slider and drawer, the
slider range, the desk's textures, which colour gets which block size, the box on the table
where random resets put blocks, and the two table slots of symbolic resets. Adding a scene E is
writing one more file.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from sim.defaults import BLOCK_COLORS, TEST_SCENE, TRAINING_SCENES

BLOCK_SIZES: dict[str, tuple[float, float, float]] = {
    "small": (0.04, 0.04, 0.04),
    "middle": (0.056, 0.04, 0.04),
    "big": (0.08, 0.04, 0.04),
}
COLORS = BLOCK_COLORS
BUILTIN_DIR = Path(__file__).with_name("scenes")


@dataclass(frozen=True)
class Texture:
    """A procedural wood texture: base colour, grain colour (RGB in 0..1), grain density, seed."""

    base: tuple[float, float, float]
    grain: tuple[float, float, float]
    rings: float = 18.0
    seed: int = 0

    @staticmethod
    def from_dict(d: dict, where: str) -> "Texture":
        _require(d, ("base", "grain"), where)
        return Texture(base=_rgb(d["base"], f"{where}.base"), grain=_rgb(d["grain"], f"{where}.grain"),
                       rings=float(d.get("rings", 18.0)), seed=int(d.get("seed", 0)))


@dataclass(frozen=True)
class SceneSpec:
    name: str
    description: str
    button_x: float
    switch_x: float
    slider_x: float
    drawer_x: float
    slider_range: float
    drawer_range: float
    block_sizes: dict[str, str]
    desk_texture: Texture
    drawer_texture: Texture
    slider_texture: Texture
    table_box: tuple[tuple[float, float], tuple[float, float]]  # (x range, y range), world frame
    table_slots: tuple[tuple[float, float], tuple[float, float]]
    source: str = field(default="", compare=False)

    def block_extent(self, color: str) -> tuple[float, float, float]:
        """Full size (x, y, z) in metres of the block of ``color`` in this scene."""
        return BLOCK_SIZES[self.block_sizes[color]]

    def slider_compartments(self) -> tuple[float, float]:
        """x centres of the left and right shelf compartments (behind the sliding door)."""
        return (self.slider_x - 0.14, self.slider_x + 0.17)


def _require(d: dict, keys, where: str) -> None:
    missing = [k for k in keys if k not in d]
    if missing:
        raise ValueError(f"{where}: missing key(s) {', '.join(missing)}")


def _rgb(v, where: str) -> tuple[float, float, float]:
    if not (isinstance(v, (list, tuple)) and len(v) == 3
            and all(isinstance(c, (int, float)) and 0 <= c <= 1 for c in v)):
        raise ValueError(f"{where}: expected 3 numbers in [0, 1], got {v!r}")
    return tuple(float(c) for c in v)


def _range(v, where: str) -> tuple[float, float]:
    if not (isinstance(v, (list, tuple)) and len(v) == 2 and float(v[0]) < float(v[1])):
        raise ValueError(f"{where}: expected [low, high] with low < high, got {v!r}")
    return (float(v[0]), float(v[1]))


def scene_from_dict(d: dict, source: str = "<dict>") -> SceneSpec:
    """Validate a scene description and build a SceneSpec; errors name the file and the key."""
    keys = ("name", "button_x", "switch_x", "slider_x", "drawer_x", "slider_range", "block_sizes",
            "desk_texture", "table_box", "table_slots")
    _require(d, keys, source)
    sizes = d["block_sizes"]
    if set(sizes) != set(COLORS):
        raise ValueError(f"{source}: block_sizes must give each of {', '.join(COLORS)}, got {sorted(sizes)}")
    for color, size in sizes.items():
        if size not in BLOCK_SIZES:
            raise ValueError(f"{source}: block_sizes.{color} is {size!r}; choose one of: {', '.join(BLOCK_SIZES)}")
    for key in ("button_x", "switch_x", "slider_x", "drawer_x"):
        if not -0.45 <= float(d[key]) <= 0.45:
            raise ValueError(f"{source}: {key}={d[key]} is off the desk; valid: -0.45 to 0.45")
    slider_range = float(d["slider_range"])
    if not 0.1 <= slider_range <= 0.35:
        raise ValueError(f"{source}: slider_range={slider_range} outside 0.1 to 0.35")
    desk = Texture.from_dict(d["desk_texture"], f"{source}: desk_texture")
    box = d["table_box"]
    _require(box, ("x", "y"), f"{source}: table_box")
    slots = d["table_slots"]
    if len(slots) != 2:
        raise ValueError(f"{source}: table_slots must hold two (x, y) pairs, got {slots!r}")
    return SceneSpec(
        name=str(d["name"]),
        description=str(d.get("description", "")),
        button_x=float(d["button_x"]),
        switch_x=float(d["switch_x"]),
        slider_x=float(d["slider_x"]),
        drawer_x=float(d["drawer_x"]),
        slider_range=slider_range,
        drawer_range=float(d.get("drawer_range", 0.22)),
        block_sizes=dict(sizes),
        desk_texture=desk,
        drawer_texture=(Texture.from_dict(d["drawer_texture"], f"{source}: drawer_texture")
                        if "drawer_texture" in d else desk),
        slider_texture=(Texture.from_dict(d["slider_texture"], f"{source}: slider_texture")
                        if "slider_texture" in d else desk),
        table_box=(_range(box["x"], f"{source}: table_box.x"), _range(box["y"], f"{source}: table_box.y")),
        table_slots=tuple((float(s[0]), float(s[1])) for s in slots),
        source=source,
    )


def _search_dirs() -> list[Path]:
    extra = [Path(p) for p in os.environ.get("SIM_SCENE_PATH", "").split(os.pathsep) if p]
    return [*extra, BUILTIN_DIR]


def list_scenes() -> list[str]:
    """Names of every scene found in $SIM_SCENE_PATH and the built-in folder."""
    names = set()
    for d in _search_dirs():
        if d.is_dir():
            names.update(f.stem for f in d.glob("*.json"))
    return sorted(names)


def load_scene(name_or_path: str | os.PathLike) -> SceneSpec:
    """Load a scene by name (A, B, C, D, or one in $SIM_SCENE_PATH) or from a .json path."""
    if isinstance(name_or_path, SceneSpec):
        return name_or_path
    text = str(name_or_path)
    if text.endswith(".json"):
        path = Path(text)
        if not path.is_file():
            raise FileNotFoundError(f"scene file {text!r} does not exist")
    else:
        path = next((d / f"{text}.json" for d in _search_dirs() if (d / f"{text}.json").is_file()), None)
        if path is None:
            raise ValueError(f"unknown scene {text!r}; choose one of: {', '.join(list_scenes())} "
                             "(or a path to a .json file)")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"scene file {str(path)!r} is not valid JSON: {e}") from e
    return scene_from_dict(data, source=str(path))


# ------------------------------------------------------------------------------ the held-out scene
HELD_OUT_SCENES = (TEST_SCENE,)  # the zero-shot test scene: never rendered for tuning, training or choosing
TRAIN_SCENES = TRAINING_SCENES


def training_scenes(scenes: str | Sequence[str]) -> list[str]:
    """The scenes of a ``--scenes`` list for tuning, training or choosing: each is loaded through sim's
    scene loader (a name, one in $SIM_SCENE_PATH, or a .json path) and refused when the loaded scene
    is held out, by its name, so a path to a copy of D.json is refused as well; unknown scenes are
    named with the valid choices. Bare names are case-insensitive (``a`` is ``A``)."""
    items = [x.strip() for x in scenes.split(",")] if isinstance(scenes, str) else [str(x).strip() for x in scenes]
    items = [x for x in items if x]
    if not items:
        raise ValueError(f"no scenes given; use {', '.join(TRAIN_SCENES)}")
    known = list_scenes()
    out = []
    for item in items:
        name = item.upper() if not item.endswith(".json") and item not in known and item.upper() in known else item
        try:
            spec = load_scene(name)
        except (ValueError, FileNotFoundError) as e:
            raise ValueError(f"unknown scene {item!r} in --scenes: {e}; use {', '.join(TRAIN_SCENES)}") from e
        if spec.name in HELD_OUT_SCENES:
            what = f"scene {spec.name}" if name == spec.name else f"scene {item!r} (scene {spec.name}, by its name)"
            raise ValueError(f"{what} is held out; use {', '.join(TRAIN_SCENES)}: {spec.name} is the zero-shot test "
                             "scene, never tuned, trained or chosen on")
        out.append(name)
    return out
