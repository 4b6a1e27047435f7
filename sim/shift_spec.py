"""Visual shifts as data: what changes between the clean renders and the live camera, from JSON files.

A shift file (``sim/shifts/<name>.json``, or any folder listed in $SIM_SHIFT_PATH, or a path to a
.json file) names one shift and gives its settings at two severities::

    {"name": "noise", "description": "...", "severities": {"1": {"noise_std": 6}, "2": {"noise_std": 16}}}

``load_shift("noise")`` is the higher severity (2), ``load_shift("noise:1")`` the lower one,
``load_shift("clean")`` no shift at all. A severity holds any of these settings:

- ``light``: the renderer's light: ``direction`` [x, y, z], ``color`` [r, g, b] (0..1), ``distance``,
  ``ambient``, ``diffuse``, ``specular`` (coefficients) and ``shadow`` (bool); PyBullet's
  getCameraImage options, for both views (with shadows the static view is rendered directly, not
  composited, since a shadow falls across layers);
- ``white_balance`` [r, g, b]: per-channel gains (a colour temperature); ``gain``: one gain;
- ``noise_std``: Gaussian sensor noise (0..255 units), drawn per pixel and channel from the
  episode's seeded generator;
- ``jpeg_quality`` (1..100): JPEG compression and decompression (OpenCV);
- ``blur``: ``{"kind": "motion", "size": px, "angle": deg}`` or ``{"kind": "defocus", "size": px}``;
- ``camera``: the static camera's pose offset: ``eye`` and ``target`` [dx, dy, dz] in metres and
  ``roll`` in degrees (the gripper camera rides on the hand and does not move);
- ``textures``: ``desk`` / ``drawer`` / ``slider`` wood textures replacing the scene's
  (``{"base", "grain", "rings", "seed"}`` as in scene files);
- ``distractors``: objects standing on the table, ``{"shape": "box", "size": [x, y, z]}`` or
  ``{"shape": "cylinder", "size": [radius, height]}`` with ``rgba`` (0..1), ``position`` [x, y] and
  ``yaw`` (degrees): confusable colours (orange, purple, dark red) or clutter. The robot can push
  them; the task oracle ignores them (they are in no contact set) and segmentation shows them as
  background. Put them outside the scene's reset box, where no block starts.

Shifts apply to the live scene only, when asked for (``CalvinLikeEnv(shift=...)``, ``policy.eval
--shift``, ``segmenters.tools.bench --shift``): never to a data set's recordings or to training renders.
Image settings apply in the order light (at render time), white balance, gain, blur, noise, JPEG.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

BUILTIN_DIR = Path(__file__).with_name("shifts")
CLEAN = "clean"
SEVERITIES = ("1", "2")
DEFAULT_SEVERITY = "2"
KEYS = ("light", "white_balance", "gain", "noise_std", "jpeg_quality", "blur", "camera", "textures", "distractors")
LIGHT_KEYS = {"direction": "lightDirection", "color": "lightColor", "distance": "lightDistance",
              "ambient": "lightAmbientCoeff", "diffuse": "lightDiffuseCoeff", "specular": "lightSpecularCoeff",
              "shadow": "shadow"}
BLUR_KINDS = ("motion", "defocus")
TEXTURE_PARTS = ("desk", "drawer", "slider")


@dataclass(frozen=True)
class Shift:
    """One shift at one severity (``Shift()`` is the clean camera)."""

    name: str = CLEAN
    severity: str = ""
    description: str = "no shift"
    settings: Mapping[str, Any] = field(default_factory=dict)
    source: str = field(default="", compare=False)

    @property
    def label(self) -> str:
        return self.name if self.name == CLEAN else f"{self.name}:{self.severity}"

    @property
    def clean(self) -> bool:
        return not self.settings

    def identity(self) -> dict[str, Any]:
        """What determines the shifted images (for cache keys and run configs)."""
        return {"name": self.label, "settings": json.loads(json.dumps(self.settings, sort_keys=True))}

    # ------------------------------------------------------------- render time
    def render_options(self) -> dict[str, Any]:
        """Extra getCameraImage keyword arguments (the light)."""
        light = self.settings.get("light") or {}
        out = {}
        for k, v in light.items():
            out[LIGHT_KEYS[k]] = (int(bool(v)) if k == "shadow"
                                  else list(v) if isinstance(v, (list, tuple)) else float(v))
        return out

    @property
    def shadows(self) -> bool:
        return bool((self.settings.get("light") or {}).get("shadow", False))

    def static_pose(self, eye: np.ndarray, target: np.ndarray,
                    up: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The static camera's (eye, target, up) with the shift's pose offset."""
        cam = self.settings.get("camera") or {}
        eye = np.asarray(eye, float) + np.asarray(cam.get("eye", (0, 0, 0)), float)
        target = np.asarray(target, float) + np.asarray(cam.get("target", (0, 0, 0)), float)
        up = np.asarray(up, float)
        roll = np.deg2rad(float(cam.get("roll", 0.0)))
        if roll:
            axis = (target - eye) / np.linalg.norm(target - eye)
            # Rodrigues: turn the up vector about the viewing axis
            up = up * np.cos(roll) + np.cross(axis, up) * np.sin(roll) + axis * np.dot(axis, up) * (1 - np.cos(roll))
        return eye, target, up

    @property
    def distractors(self) -> list[dict]:
        return list(self.settings.get("distractors") or [])

    def scene(self, spec):
        """The scene spec with the shift's textures."""
        from sim.scene_spec import Texture

        tex = self.settings.get("textures") or {}
        if not tex:
            return spec
        return replace(spec, **{f"{part}_texture": Texture.from_dict(d, f"shift {self.label}: textures.{part}")
                                for part, d in tex.items()})

    # ------------------------------------------------------------- image time
    def apply_image(self, rgb: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """The shifted uint8 RGB image (H, W, 3); the clean shift returns the image itself."""
        s = self.settings
        if not any(k in s for k in ("white_balance", "gain", "noise_std", "jpeg_quality", "blur")):
            return rgb
        img = rgb.astype(np.float32)
        if "white_balance" in s:
            img *= np.asarray(s["white_balance"], np.float32)[None, None, :]
        if "gain" in s:
            img *= float(s["gain"])
        if "blur" in s:
            img = _blur(np.clip(img, 0, 255), s["blur"])
        if "noise_std" in s:
            rng = rng if rng is not None else np.random.default_rng(0)
            img = img + rng.normal(0.0, float(s["noise_std"]), img.shape).astype(np.float32)
        out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        if "jpeg_quality" in s:
            import cv2

            ok, buf = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(s["jpeg_quality"])])
            out = np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])
        return out


def _blur(img: np.ndarray, blur: Mapping[str, Any]) -> np.ndarray:
    import cv2

    size = max(1, int(blur["size"]))
    if blur["kind"] == "defocus":
        k = np.zeros((2 * size + 1, 2 * size + 1), np.float32)
        cv2.circle(k, (size, size), size, 1.0, -1)
    else:  # motion: a line of ``size`` pixels at ``angle`` degrees
        k = np.zeros((size, size), np.float32)
        k[size // 2, :] = 1.0
        rot = cv2.getRotationMatrix2D(((size - 1) / 2, (size - 1) / 2), float(blur.get("angle", 0.0)), 1.0)
        k = cv2.warpAffine(k, rot, (size, size))
    k /= max(float(k.sum()), 1e-6)
    return cv2.filter2D(img, -1, k, borderType=cv2.BORDER_REFLECT)


# ----------------------------------------------------------------------------- loading
def search_dirs() -> list[Path]:
    extra = [Path(p) for p in os.environ.get("SIM_SHIFT_PATH", "").split(os.pathsep) if p]
    return [*extra, BUILTIN_DIR]


def list_shifts() -> list[str]:
    """Names of every shift file found (built-ins and $SIM_SHIFT_PATH), plus ``clean``."""
    names = {CLEAN}
    for d in search_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.json"))
    return sorted(names)


def _check_severity(d: Mapping[str, Any], where: str) -> dict[str, Any]:
    if not isinstance(d, Mapping):
        raise ValueError(f"{where}: a severity must be an object of settings, got {d!r}")
    unknown = sorted(set(d) - set(KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown setting(s) {', '.join(unknown)}; valid: {', '.join(KEYS)}")
    light = d.get("light", {})
    bad = sorted(set(light) - set(LIGHT_KEYS))
    if bad:
        raise ValueError(f"{where}.light: unknown key(s) {', '.join(bad)}; valid: {', '.join(LIGHT_KEYS)}")
    for key in ("white_balance",):
        if key in d and not (isinstance(d[key], list) and len(d[key]) == 3
                             and all(isinstance(v, (int, float)) and v > 0 for v in d[key])):
            raise ValueError(f"{where}.{key}: expected 3 positive numbers, got {d[key]!r}")
    for key in ("gain", "noise_std"):
        if key in d and not (isinstance(d[key], (int, float)) and d[key] >= 0):
            raise ValueError(f"{where}.{key}: expected a number >= 0, got {d[key]!r}")
    if "jpeg_quality" in d and not (isinstance(d["jpeg_quality"], int) and 1 <= d["jpeg_quality"] <= 100):
        raise ValueError(f"{where}.jpeg_quality: expected an integer in 1..100, got {d['jpeg_quality']!r}")
    if "blur" in d:
        b = d["blur"]
        if not (isinstance(b, Mapping) and b.get("kind") in BLUR_KINDS and isinstance(b.get("size"), int)
                and b["size"] >= 1):
            raise ValueError(f"{where}.blur: expected {{\"kind\": one of {', '.join(BLUR_KINDS)}, "
                             f"\"size\": pixels >= 1}}, got {b!r}")
    cam = d.get("camera", {})
    bad = sorted(set(cam) - {"eye", "target", "roll"})
    if bad:
        raise ValueError(f"{where}.camera: unknown key(s) {', '.join(bad)}; valid: eye, target, roll")
    for i, obj in enumerate(d.get("distractors", [])):
        w = f"{where}.distractors[{i}]"
        if not isinstance(obj, Mapping) or obj.get("shape") not in ("box", "cylinder"):
            raise ValueError(f"{w}: expected an object with shape box or cylinder, got {obj!r}")
        n = 3 if obj["shape"] == "box" else 2
        if not (isinstance(obj.get("size"), list) and len(obj["size"]) == n
                and all(isinstance(v, (int, float)) and v > 0 for v in obj["size"])):
            raise ValueError(f"{w}.size: expected {n} positive numbers for a {obj['shape']}, got {obj.get('size')!r}")
        if not (isinstance(obj.get("rgba"), list) and len(obj["rgba"]) == 4
                and all(isinstance(v, (int, float)) and 0 <= v <= 1 for v in obj["rgba"])):
            raise ValueError(f"{w}.rgba: expected 4 numbers in [0, 1], got {obj.get('rgba')!r}")
        if not (isinstance(obj.get("position"), list) and len(obj["position"]) == 2):
            raise ValueError(f"{w}.position: expected [x, y] on the table, got {obj.get('position')!r}")
    tex = d.get("textures", {})
    bad = sorted(set(tex) - set(TEXTURE_PARTS))
    if bad:
        raise ValueError(f"{where}.textures: unknown part(s) {', '.join(bad)}; valid: {', '.join(TEXTURE_PARTS)}")
    return dict(d)


def _find(name: str) -> Path:
    p = Path(name)
    if p.suffix == ".json":
        if not p.is_file():
            raise ValueError(f"shift file {name} does not exist")
        return p
    for d in search_dirs():
        f = d / f"{name}.json"
        if f.is_file():
            return f
    raise ValueError(f"unknown shift {name!r}; choose one of: {', '.join(list_shifts())} (or a .json path; "
                     f"more in $SIM_SHIFT_PATH)")


def load_shift(spec: "str | Shift | None") -> Shift:
    """``"noise"`` (severity 2), ``"noise:1"``, ``"clean"``, a .json path (``path.json:1``) or a Shift."""
    if isinstance(spec, Shift):
        return spec
    if spec is None or str(spec).strip() in ("", CLEAN):
        return Shift()
    from sim.specs import parse_spec

    name, options = parse_spec(str(spec).strip(), "shift", positional="severity")  # noise:1 is noise:severity=1
    bad = sorted(set(options) - {"severity"})
    if bad:
        raise ValueError(f"bad shift {spec!r}: unknown option(s) {', '.join(bad)}; a shift takes severity "
                         f"(NAME:severity=1, or NAME:1)")
    severity = options.get("severity", DEFAULT_SEVERITY)
    if severity not in SEVERITIES:
        raise ValueError(f"bad shift {spec!r}: severity {severity!r}; choose one of: {', '.join(SEVERITIES)} "
                         f"(NAME alone is severity {DEFAULT_SEVERITY})")
    path = _find(name)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(data, dict) or not isinstance(data.get("severities"), dict):
        raise ValueError(f"{path}: expected {{\"name\", \"description\", \"severities\": {{\"1\": ..., \"2\": ...}}}}")
    sev = data["severities"]
    missing = [s for s in SEVERITIES if s not in sev]
    if missing:
        raise ValueError(f"{path}: severities {', '.join(missing)} missing (each shift has {', '.join(SEVERITIES)})")
    settings = _check_severity(sev[severity], f"{path}: severities.{severity}")
    return Shift(name=str(data.get("name") or path.stem), severity=severity,
                 description=str(data.get("description", "")), settings=settings, source=str(path))
