"""``hsv``: the paper's colour-threshold masker with positional filters, tuned to our renders.

Per object and view (all numbers in one JSON file, ``hsv_params.json`` by default) a rule, or a
list of rules whose masks are unioned (e.g. the lightbulb: yellow when on, with no filter; white
when off, with shape and context filters). A rule has:

- ``hsv``: inclusive OpenCV HSV ranges (H in 0..179, S and V in 0..255), unioned;
- ``rows`` / ``cols``: the rectangle of the image that is kept, as fractions of H and W
  (the paper's positional filters);
- ``context`` (optional): keep only blobs whose surrounding ring of ``ring`` pixels has at least
  ``min_fraction`` of its pixels in the context's HSV ranges (the paper's "surrounding pixels":
  e.g. a white button is a white blob on wood);
- ``area``, ``aspect``, ``elongation`` (optional): keep only blobs (8-connected) whose area (as a
  fraction of H x W), bounding-box height / width, and rotated-rectangle long / short side lie
  in these [low, high] ranges (the paper's "area and orientation of the object");
- ``dilate``: grow the kept mask by this many pixels (the paper's 3 x 3 blur is 1).

``preprocess`` (optional; none in the shipped files) makes a light-invariant variant: before the
thresholds, ``median`` (an odd aperture, 0: none) smooths sensor noise and compression blocks, and
``white_balance`` corrects the camera's colour and gain towards ``reference`` (per view, the mean
R, G, B of clean A-C renders): ``gray_world`` scales each channel so its mean matches the
reference's, ``brightness`` scales all three by one factor (the mean's), ``none`` leaves them.
``segmenters.tools.hsv_robust`` chooses these on A-C and writes such a file.

``task_filters`` narrow the rectangle for a task (the paper keeps the top half of the static
view for push_into_drawer and unstack_block); they apply to block queries with that task.
The whole filtered mask is kept, not only the largest blob, as in the paper. Input images are
RGB, as the simulator and CALVIN's data give them.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from segmenters.base import VIEWS, Option, Query, Requirements, Segmenter
from sim.tasks import BLOCKS, OBJECTS, TASKS

DEFAULT_PARAMS = Path(__file__).with_name("hsv_params.json")
_RULE_KEYS = ("hsv", "rows", "cols", "area", "aspect", "elongation", "context", "dilate")
_HSV_MAX = (179, 255, 255)
_TOP_KEYS = ("notes", "provenance", "search", "objects", "task_filters", "preprocess")
WHITE_BALANCES = ("none", "gray_world", "brightness")


@dataclass(frozen=True)
class Context:
    ranges: tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...]
    ring: int
    min_fraction: float


@dataclass(frozen=True)
class Rule:
    """How one object is found in one view."""

    ranges: tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...]
    rows: tuple[float, float] = (0.0, 1.0)
    cols: tuple[float, float] = (0.0, 1.0)
    area: tuple[float, float] | None = None
    aspect: tuple[float, float] | None = None
    elongation: tuple[float, float] | None = None
    context: Context | None = None
    dilate: int = 1


def _ranges(value: Any, where: str) -> tuple:
    ok = isinstance(value, list) and value and all(
        isinstance(r, list) and len(r) == 2 and all(isinstance(t, list) and len(t) == 3 for t in r) for r in value)
    if not ok:
        raise ValueError(f"{where}: expected a list of [[h, s, v], [h, s, v]] ranges, got {value!r}")
    out = []
    for lo, hi in value:
        for k, (a, b, top) in enumerate(zip(lo, hi, _HSV_MAX)):
            if not (isinstance(a, int) and isinstance(b, int) and 0 <= a <= b <= top):
                raise ValueError(f"{where}: channel {'HSV'[k]} range {a}..{b} must be integers with "
                                 f"0 <= low <= high <= {top}")
        out.append((tuple(lo), tuple(hi)))
    return tuple(out)


def _fractions(value: Any, where: str) -> tuple[float, float]:
    if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, (int, float)) for v in value)
            and 0.0 <= value[0] < value[1] <= 1.0):
        raise ValueError(f"{where}: expected [low, high] fractions with 0 <= low < high <= 1, got {value!r}")
    return (float(value[0]), float(value[1]))


def _interval(value: Any, where: str) -> tuple[float, float] | None:
    if value is None:
        return None
    if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, (int, float)) for v in value)
            and 0.0 <= value[0] <= value[1]):
        raise ValueError(f"{where}: expected [low, high] with 0 <= low <= high, got {value!r}")
    return (float(value[0]), float(value[1]))


def _rule(d: Any, where: str) -> Rule:
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected an object with keys {', '.join(_RULE_KEYS)}, got {d!r}")
    unknown = sorted(set(d) - set(_RULE_KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)}; valid: {', '.join(_RULE_KEYS)}")
    if "hsv" not in d:
        raise ValueError(f"{where}: missing key 'hsv'")
    context = None
    if d.get("context") is not None:
        c = d["context"]
        if not isinstance(c, dict) or set(c) != {"hsv", "ring", "min_fraction"}:
            raise ValueError(f"{where}.context: expected keys hsv, ring, min_fraction, got {c!r}")
        if not (isinstance(c["ring"], int) and c["ring"] >= 1 and 0.0 <= float(c["min_fraction"]) <= 1.0):
            raise ValueError(f"{where}.context: ring must be an integer >= 1 and min_fraction in [0, 1], got {c!r}")
        context = Context(_ranges(c["hsv"], f"{where}.context.hsv"), c["ring"], float(c["min_fraction"]))
    if "dilate" in d and not (isinstance(d["dilate"], int) and not isinstance(d["dilate"], bool) and d["dilate"] >= 0):
        raise ValueError(f"{where}.dilate: expected an integer >= 0, got {d['dilate']!r}")
    return Rule(ranges=_ranges(d["hsv"], f"{where}.hsv"),
                rows=_fractions(d.get("rows", [0, 1]), f"{where}.rows"),
                cols=_fractions(d.get("cols", [0, 1]), f"{where}.cols"),
                area=_interval(d.get("area"), f"{where}.area"),
                aspect=_interval(d.get("aspect"), f"{where}.aspect"),
                elongation=_interval(d.get("elongation"), f"{where}.elongation"),
                context=context, dilate=int(d.get("dilate", 1)))


@dataclass(frozen=True)
class Preprocess:
    """What is done to an RGB image before the thresholds (nothing by default)."""

    white_balance: str = "none"
    reference: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    median: int = 0

    @staticmethod
    def from_dict(d: Any, where: str) -> "Preprocess":
        if d is None:
            return Preprocess()
        keys = ("white_balance", "reference", "median")
        if not isinstance(d, dict) or set(d) - set(keys):
            raise ValueError(f"{where}: expected an object with keys {', '.join(keys)}, got {d!r}")
        wb, median = d.get("white_balance", "none"), d.get("median", 0)
        if wb not in WHITE_BALANCES:
            raise ValueError(f"{where}.white_balance: unknown {wb!r}; choose one of: {', '.join(WHITE_BALANCES)}")
        if not (isinstance(median, int) and not isinstance(median, bool)
                and (median == 0 or (median >= 3 and median % 2))):
            raise ValueError(f"{where}.median: {median!r} must be 0 or an odd aperture >= 3")
        ref = d.get("reference") or {}
        if wb != "none" and set(ref) != set(VIEWS):
            raise ValueError(f"{where}.reference: white_balance {wb!r} needs the mean R, G, B of each view "
                             f"({', '.join(VIEWS)}), got {ref!r}")
        for view, rgb in ref.items():
            if view not in VIEWS or not (isinstance(rgb, list) and len(rgb) == 3 and all(
                    isinstance(c, (int, float)) and 0 < c <= 255 for c in rgb)):
                raise ValueError(f"{where}.reference.{view}: expected three channel means in (0, 255], got {rgb!r}")
        return Preprocess(wb, tuple((v, tuple(float(c) for c in ref[v])) for v in VIEWS if v in ref), median)

    @property
    def active(self) -> bool:
        return self.white_balance != "none" or self.median > 0

    def apply(self, image: np.ndarray, view: str) -> np.ndarray:
        """The RGB uint8 image the thresholds see."""
        import cv2

        out = np.ascontiguousarray(image)
        if self.median:
            out = cv2.medianBlur(out, self.median)
        if self.white_balance != "none":
            ref = np.array(dict(self.reference)[view], np.float32)
            mean = np.maximum(out.reshape(-1, 3).mean(axis=0, dtype=np.float64), 1.0).astype(np.float32)
            gain = (ref / mean if self.white_balance == "gray_world"
                    else np.full(3, ref.mean() / mean.mean(), np.float32))
            out = np.clip(out.astype(np.float32) * gain, 0, 255).astype(np.uint8)
        return out


@dataclass(frozen=True)
class HSVParams:
    """All rules: (object, view) -> Rules (their masks are unioned), and (task, view) -> rectangle
    for block queries."""

    rules: dict[tuple[str, str], tuple[Rule, ...]]
    task_filters: dict[tuple[str, str], tuple[tuple[float, float], tuple[float, float]]]
    source: str
    digest: str
    preprocess: Preprocess = Preprocess()

    @staticmethod
    def load(path: str | Path = DEFAULT_PARAMS) -> "HSVParams":
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"hsv params file {str(path)!r} does not exist")
        text = path.read_text()
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"hsv params file {str(path)!r} is not valid JSON: {e}") from e
        return HSVParams.from_dict(data, str(path), hashlib.sha1(text.encode()).hexdigest()[:12])

    @staticmethod
    def from_dict(data: dict, source: str = "<dict>", digest: str = "") -> "HSVParams":
        unknown = sorted(set(data) - set(_TOP_KEYS))
        if unknown:
            raise ValueError(f"{source}: unknown top-level key(s) {', '.join(unknown)}; valid: {', '.join(_TOP_KEYS)}")
        objects = data.get("objects")
        if not isinstance(objects, dict):
            raise ValueError(f"{source}: missing 'objects' (object -> view -> rule)")
        rules = {}
        for obj in OBJECTS:
            if obj not in objects:
                raise ValueError(f"{source}: no rules for object {obj!r}; every one of {', '.join(OBJECTS)} needs them")
            for view in VIEWS:
                if view not in objects[obj]:
                    raise ValueError(f"{source}: objects.{obj} has no {view!r} rule; views: {', '.join(VIEWS)}")
                entry, where = objects[obj][view], f"{source}: objects.{obj}.{view}"
                if isinstance(entry, list):
                    if not entry:
                        raise ValueError(f"{where}: an empty list of rules")
                    rules[(obj, view)] = tuple(_rule(d, f"{where}[{k}]") for k, d in enumerate(entry))
                else:
                    rules[(obj, view)] = (_rule(entry, where),)
        extra = sorted(set(objects) - set(OBJECTS))
        if extra:
            raise ValueError(f"{source}: unknown object(s) {', '.join(extra)}; valid: {', '.join(OBJECTS)}")
        filters = {}
        for task, views in (data.get("task_filters") or {}).items():
            if task not in TASKS:
                raise ValueError(f"{source}: task_filters has unknown task {task!r}; choose one of: {', '.join(TASKS)}")
            for view, rect in views.items():
                if view not in VIEWS:
                    raise ValueError(f"{source}: task_filters.{task} has unknown view {view!r}; "
                                     f"views: {', '.join(VIEWS)}")
                where = f"{source}: task_filters.{task}.{view}"
                filters[(task, view)] = (_fractions(rect.get("rows", [0, 1]), where + ".rows"),
                                         _fractions(rect.get("cols", [0, 1]), where + ".cols"))
        if not digest:
            digest = hashlib.sha1(json.dumps(data, sort_keys=True).encode()).hexdigest()[:12]
        return HSVParams(rules, filters, source, digest, Preprocess.from_dict(data.get("preprocess"),
                                                                              f"{source}: preprocess"))


def in_ranges(hsv: np.ndarray, ranges) -> np.ndarray:
    """Bool mask of pixels of an HSV image (H, W, 3) inside any of ``ranges``."""
    import cv2

    out = np.zeros(hsv.shape[:2], dtype=np.uint8)
    for lo, hi in ranges:
        out |= cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))
    return out > 0


def _rectangle(shape: tuple[int, int], rows, cols) -> tuple[slice, slice]:
    h, w = shape
    return (slice(int(round(rows[0] * h)), int(round(rows[1] * h))),
            slice(int(round(cols[0] * w)), int(round(cols[1] * w))))


def apply_rule(hsv: np.ndarray, rule: Rule, *, positional: bool = True, extra_rect: tuple | None = None,
               use_context: bool = True, colour: np.ndarray | None = None) -> np.ndarray:
    """The bool mask (H, W) that ``rule`` gives on an HSV image (H, W, 3); ``colour`` may hold the
    precomputed ``in_ranges(hsv, rule.ranges)`` (the tuner reuses it)."""
    import cv2

    mask = in_ranges(hsv, rule.ranges) if colour is None else colour.copy()
    if positional:
        keep = np.zeros_like(mask)
        keep[_rectangle(mask.shape, rule.rows, rule.cols)] = True
        if extra_rect is not None:
            narrow = np.zeros_like(mask)
            narrow[_rectangle(mask.shape, *extra_rect)] = True
            keep &= narrow
        mask &= keep
    if mask.any() and (rule.area or rule.aspect or rule.elongation or (use_context and rule.context)):
        mask = _filter_blobs(hsv, mask, rule, use_context)
    if rule.dilate and mask.any():
        k = 2 * rule.dilate + 1
        mask = cv2.dilate(mask.astype(np.uint8), np.ones((k, k), np.uint8)) > 0
    return mask


def _inside(value: float, interval: tuple[float, float] | None) -> bool:
    return interval is None or interval[0] <= value <= interval[1]


def elongation(points: np.ndarray) -> float:
    """Long side / short side of the rotated rectangle around pixel coordinates ``points``."""
    import cv2

    (_, _), (a, b), _ = cv2.minAreaRect(points)
    a, b = a + 1.0, b + 1.0  # from pixel centres to pixel extents
    return max(a, b) / min(a, b)


def blob_shapes(mask: np.ndarray) -> list[tuple[float, float, float]]:
    """(area fraction, bounding-box height / width, elongation) of each 8-connected blob of ``mask``."""
    import cv2

    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    total = mask.shape[0] * mask.shape[1]
    out = []
    for i in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[i])
        points = cv2.findNonZero((labels[y:y + h, x:x + w] == i).astype(np.uint8))
        out.append((area / total, h / w, elongation(points)))
    return out


def _context_fraction(context: np.ndarray, blob: np.ndarray, ring: int, box: tuple[int, int, int, int]) -> float:
    """Share of the ``ring``-pixel band around ``blob`` that is context; the band's pixels outside
    the image count as not context (a blob cut by the border is not known to sit on context)."""
    import cv2

    x, y, w, h = box
    pad = ring + 1
    window = np.zeros((h + 2 * pad, w + 2 * pad), np.uint8)
    ctx = np.zeros_like(window, dtype=bool)
    y0, y1, x0, x1 = y - pad, y + h + pad, x - pad, x + w + pad
    cy0, cy1, cx0, cx1 = max(y0, 0), min(y1, blob.shape[0]), max(x0, 0), min(x1, blob.shape[1])
    window[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0] = blob[cy0:cy1, cx0:cx1]
    ctx[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0] = context[cy0:cy1, cx0:cx1]
    band = cv2.dilate(window, np.ones((2 * ring + 1, 2 * ring + 1), np.uint8)).astype(bool) & ~window.astype(bool)
    return float(ctx[band].mean()) if band.any() else 0.0


def _filter_blobs(hsv: np.ndarray, mask: np.ndarray, rule: Rule, use_context: bool) -> np.ndarray:
    """Keep the 8-connected blobs of ``mask`` that pass the rule's area, shape and context tests."""
    import cv2

    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    total = mask.shape[0] * mask.shape[1]
    context = in_ranges(hsv, rule.context.ranges) if (use_context and rule.context) else None
    good = np.zeros(n, dtype=bool)
    for i in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[i])
        if not (_inside(area / total, rule.area) and _inside(h / w, rule.aspect)):
            continue
        if rule.elongation is not None:
            points = cv2.findNonZero((labels[y:y + h, x:x + w] == i).astype(np.uint8))
            if not _inside(elongation(points), rule.elongation):
                continue
        if context is not None and _context_fraction(context, labels == i, rule.context.ring,
                                                     (x, y, w, h)) < rule.context.min_fraction:
            continue
        good[i] = True
    return good[labels]


class HSVSegmenter(Segmenter):
    name = "hsv"
    summary = "the paper's HSV colour ranges plus positional filters, tuned on renders of scenes A-C"
    options = (
        Option("params", str, "default", "JSON file of HSV ranges and filters per object and view "
                                         "('default': segmenters/hsv_params.json)"),
        Option("positional", bool, True, "apply the rectangles (positional and task filters); false: no rectangle"),
        Option("context", bool, True, "apply the surrounding-pixel (context) filters"),
        Option("task_filters", bool, True, "apply the per-task rectangles (e.g. push_into_drawer) to blocks"),
    )
    requirements = Requirements(device="cpu")

    def __init__(self, **options) -> None:
        super().__init__(**options)
        path = self.settings["params"]
        self.params = HSVParams.load(DEFAULT_PARAMS if path == "default" else path)

    def identity(self) -> dict[str, Any]:
        return {**super().identity(), "params_digest": self.params.digest}

    def _segment(self, image: np.ndarray, view: str, query: Query, extras: Mapping[str, np.ndarray]) -> np.ndarray:
        import cv2

        rect = None
        if self.settings["task_filters"] and query.task is not None and query.object in BLOCKS:
            rect = self.params.task_filters.get((query.task, view))
        pre = self.params.preprocess
        hsv = cv2.cvtColor(pre.apply(image, view) if pre.active else np.ascontiguousarray(image), cv2.COLOR_RGB2HSV)
        mask = np.zeros(image.shape[:2], dtype=bool)
        for rule in self.params.rules[(query.object, view)]:
            mask |= apply_rule(hsv, rule, positional=self.settings["positional"], extra_rect=rect,
                               use_context=self.settings["context"])
        return mask
