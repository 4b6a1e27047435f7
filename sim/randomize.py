"""Domain randomisation for training renders: random visual settings drawn, family by family, from ranges.

A randomisation is data (``sim/randomizations/<name>.json``, a folder in $SIM_RANDOMIZATION_PATH,
or a .json path): a name, a description and the families it draws, each with the probability
``p`` that a render gets it and its ranges::

    {"name": "photometric", "description": "...",
     "families": {"noise": {"p": 0.5, "std": [2, 20]}, "gain": {"p": 0.5, "range": [0.7, 1.4]}}}

``Randomization.sample(rng)`` draws one ``sim.shift_spec.Shift`` (validated as a shift file's
severity is), so training renders go through the same code as the live cameras' shifts. The
families and their keys (every range is [low, high], drawn uniformly):

- ``light``: ``direction_xy`` (x and y of the light direction), ``direction_z``, ``diffuse``,
  ``ambient``, ``specular`` (coefficients), ``shadow_p`` (the chance of shadows);
- ``white_balance``: ``range`` (each channel's gain); ``gain``: ``range``;
- ``noise``: ``std``; ``jpeg``: ``quality`` (integers); ``blur``: ``size`` (integer pixels; motion
  at a random angle or defocus, half each);
- ``camera``: ``eye``, ``target`` (metres, each axis in [-v, v]) and ``roll`` (degrees, in [-v, v]);
- ``textures``: ``part_p`` (each of desk, drawer, slider gets a random wood with this chance),
  ``base`` (each channel of the base colour), ``grain_ratio`` (grain = base x ratio), ``rings``;
- ``distractors``: ``count`` (integers), ``size`` (metres, each side), and random colours (any
  hue); they stand on the table outside the scene's reset box, as a shift's distractors do.

Nothing here reads a shift file. Whether the evaluation shifts (sim/shifts) stay unseen depends on
the ranges: ``sim.shift_overlap`` lists every shift value that falls inside them, and a test refuses
a randomisation with any, unless its file says why (``"overlaps_evaluation"``: the first ones, kept
so the shipped ``weights=sim_rand`` recipes retrain bit for bit). The ``*_unseen`` files keep every
evaluation value out.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

BUILTIN_DIR = Path(__file__).with_name("randomizations")
NONE = "none"
FAMILIES: dict[str, tuple[str, ...]] = {
    "light": ("p", "direction_xy", "direction_z", "diffuse", "ambient", "specular", "shadow_p"),
    "white_balance": ("p", "range"),
    "gain": ("p", "range"),
    "noise": ("p", "std"),
    "jpeg": ("p", "quality"),
    "blur": ("p", "size"),
    "camera": ("p", "eye", "target", "roll"),
    "textures": ("p", "part_p", "base", "grain_ratio", "rings"),
    "distractors": ("p", "count", "size"),
}
SCALARS = {"p", "shadow_p", "part_p", "eye", "target", "roll"}  # one number; the rest are [low, high]
DISTRACTOR_AREA = ((-0.42, 0.42), (-0.24, -0.02))  # where on the table distractors may stand (x, y)


@dataclass(frozen=True)
class Randomization:
    name: str
    description: str
    families: Mapping[str, Mapping[str, Any]]
    source: str = field(default="", compare=False)
    #: why this randomisation's ranges may hold evaluation-shift values (sim.shift_overlap); None: they may not
    overlaps_evaluation: str | None = field(default=None, compare=False)

    def identity(self) -> dict[str, Any]:
        return {"name": self.name, "families": json.loads(json.dumps(self.families, sort_keys=True))}

    def sample(self, rng: np.random.Generator, scene=None):
        """One random Shift; ``scene`` (a SceneSpec) keeps distractors off its reset box."""
        from sim.shift_spec import Shift, _check_severity

        f = self.families
        u = lambda r: float(rng.uniform(r[0], r[1]))  # noqa: E731
        s: dict[str, Any] = {}
        take = {name: bool(rng.random() < float(fam.get("p", 1.0))) for name, fam in f.items()}
        if take.get("light"):
            L = f["light"]
            light = {"direction": [u(L.get("direction_xy", (-2, 2))), u(L.get("direction_xy", (-2, 2))),
                                   u(L.get("direction_z", (0.5, 2.5)))]}
            for k in ("diffuse", "ambient", "specular"):
                if k in L:
                    light[k] = u(L[k])
            if rng.random() < float(L.get("shadow_p", 0.0)):
                light["shadow"] = True
            s["light"] = light
        if take.get("white_balance"):
            s["white_balance"] = [u(f["white_balance"]["range"]) for _ in range(3)]
        if take.get("gain"):
            s["gain"] = u(f["gain"]["range"])
        if take.get("noise"):
            s["noise_std"] = u(f["noise"]["std"])
        if take.get("jpeg"):
            lo, hi = f["jpeg"]["quality"]
            s["jpeg_quality"] = int(rng.integers(int(lo), int(hi) + 1))
        if take.get("blur"):
            lo, hi = f["blur"]["size"]
            size = int(rng.integers(int(lo), int(hi) + 1))
            s["blur"] = ({"kind": "motion", "size": size, "angle": u((0, 180))} if rng.random() < 0.5
                         else {"kind": "defocus", "size": size})
        if take.get("camera"):
            C = f["camera"]
            s["camera"] = {"eye": [u((-C.get("eye", 0), C.get("eye", 0))) for _ in range(3)],
                           "target": [u((-C.get("target", 0), C.get("target", 0))) for _ in range(3)],
                           "roll": u((-C.get("roll", 0), C.get("roll", 0)))}
        if take.get("textures"):
            T = f["textures"]
            tex = {}
            for part in ("desk", "drawer", "slider"):
                if rng.random() < float(T.get("part_p", 1.0)):
                    base = [u(T.get("base", (0.05, 0.9))) for _ in range(3)]
                    ratio = u(T.get("grain_ratio", (0.5, 0.85)))
                    tex[part] = {"base": base, "grain": [c * ratio for c in base],
                                 "rings": u(T.get("rings", (8, 30))), "seed": int(rng.integers(1 << 16))}
            if tex:
                s["textures"] = tex
        if take.get("distractors"):
            D = f["distractors"]
            lo, hi = D.get("count", (1, 3))
            s["distractors"] = [_distractor(rng, D.get("size", (0.03, 0.07)), scene)
                                for _ in range(int(rng.integers(int(lo), int(hi) + 1)))]
        return Shift(name=f"random-{self.name}", severity="", description=self.description,
                     settings=_check_severity(s, f"randomisation {self.name}"))


def _distractor(rng: np.random.Generator, size, scene) -> dict[str, Any]:
    import colorsys

    box = scene.table_box if scene is not None else ((0.0, 0.0), (0.0, 0.0))
    margin = 0.06
    for _ in range(100):
        x, y = rng.uniform(*DISTRACTOR_AREA[0]), rng.uniform(*DISTRACTOR_AREA[1])
        inside = (box[0][0] - margin <= x <= box[0][1] + margin) and (box[1][0] - margin <= y <= box[1][1] + margin)
        if not inside:
            break
    rgb = colorsys.hsv_to_rgb(float(rng.random()), float(rng.uniform(0.3, 1.0)), float(rng.uniform(0.3, 1.0)))
    if rng.random() < 0.5:
        shape = {"shape": "box", "size": [float(rng.uniform(*size)) for _ in range(3)],
                 "yaw": float(rng.uniform(0, 90))}
    else:
        shape = {"shape": "cylinder", "size": [float(rng.uniform(*size)) / 2, float(rng.uniform(*size)) * 1.5]}
    return {**shape, "rgba": [*map(float, rgb), 1.0], "position": [float(x), float(y)]}


def _check(d: Mapping[str, Any], where: str) -> dict[str, dict[str, Any]]:
    fams = d.get("families")
    if not isinstance(fams, Mapping) or not fams:
        raise ValueError(f"{where}: expected \"families\": {{family: {{\"p\": ..., ranges}}}} with at least one of "
                         f"{', '.join(FAMILIES)}")
    out = {}
    for name, fam in fams.items():
        if name not in FAMILIES:
            raise ValueError(f"{where}: unknown family {name!r}; choose from {', '.join(FAMILIES)}")
        if not isinstance(fam, Mapping):
            raise ValueError(f"{where}.{name}: expected an object of ranges, got {fam!r}")
        bad = sorted(set(fam) - set(FAMILIES[name]))
        if bad:
            raise ValueError(f"{where}.{name}: unknown key(s) {', '.join(bad)}; valid: {', '.join(FAMILIES[name])}")
        for k, v in fam.items():
            if k in SCALARS:
                if not isinstance(v, (int, float)) or v < 0 or (k.endswith("p") and v > 1):
                    raise ValueError(f"{where}.{name}.{k}: expected a number"
                                     + (" in [0, 1]" if k.endswith("p") else " >= 0")
                                     + f", got {v!r}")
            elif not (isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)
                      and v[0] <= v[1]):
                raise ValueError(f"{where}.{name}.{k}: expected [low, high] with low <= high, got {v!r}")
        for k in {"white_balance": ("range",), "gain": ("range",), "noise": ("std",), "jpeg": ("quality",),
                  "blur": ("size",)}.get(name, ()):
            if k not in fam:
                raise ValueError(f"{where}.{name}: needs {k!r}")
        out[name] = dict(fam)
    return out


def search_dirs() -> list[Path]:
    extra = [Path(p) for p in os.environ.get("SIM_RANDOMIZATION_PATH", "").split(os.pathsep) if p]
    return [*extra, BUILTIN_DIR]


def list_randomizations() -> list[str]:
    names = {NONE}
    for d in search_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.json"))
    return sorted(names)


def load_randomization(spec: "str | Randomization | None") -> Randomization | None:
    """A name (built-in or in $SIM_RANDOMIZATION_PATH), a .json path or a Randomization; ``none`` / None: None."""
    if spec is None or isinstance(spec, Randomization):
        return spec
    text = str(spec).strip()
    if text in ("", NONE):
        return None
    path = Path(text) if text.endswith(".json") else next((d / f"{text}.json" for d in search_dirs()
                                                           if (d / f"{text}.json").is_file()), None)
    if path is None or not path.is_file():
        raise ValueError(f"unknown randomisation {text!r}; choose one of: {', '.join(list_randomizations())} "
                         "(or a .json path)")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected an object with name, description and families")
    flag = data.get("overlaps_evaluation")
    if flag is not None and not (isinstance(flag, str) and flag.strip()):
        raise ValueError(f"{path}: overlaps_evaluation must say why (a sentence), got {flag!r}")
    return Randomization(name=str(data.get("name") or path.stem), description=str(data.get("description", "")),
                         families=_check(data, str(path)), source=str(path), overlaps_evaluation=flag)
