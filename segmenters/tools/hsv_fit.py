"""How well the HSV parameters fit renders of the training scenes A, B, C (never D).

    python -m segmenters.tools.hsv_fit                      # per-object IoU of hsv_params.json on A-C
    python -m segmenters.tools.hsv_fit --stats              # plus what tuning needs: ground-truth HSV
                                                      #   percentiles, where objects lie, what the
                                                      #   false-positive pixels really are
    python -m segmenters.tools.hsv_fit --params my.json --scenes A,B
    python -m segmenters.tools.hsv_fit --search --write segmenters/hsv_params.json
                                                      # re-fit the positional, blob, context and
                                                      #   dilation filters (colour ranges stay)

``--search`` is a coordinate search per object and view. The colour ranges (``hsv``) and the
context colours stay as the file gives them (set by hand from ``--stats``); the rectangle,
area, aspect, elongation, context ring and dilation take candidate values made from the
ground truth of the training renders (its extents and blob-shape percentiles, with margins),
and each candidate is kept if it raises the *frame score*: the mean over frames of the IoU where
the object is in view and of 1 / 0 for an empty / non-empty mask where it is not.

It renders its own seeded set (seed 1 by default; the benchmark uses seed 0), so the benchmark's
A-C numbers are on states the parameters were not tuned on. Scene D is refused: it is the
held-out test scene.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from collections import Counter

import numpy as np

from segmenters.base import VIEWS, Query
from segmenters.hsv import DEFAULT_PARAMS, HSVParams, HSVSegmenter, _rule, apply_rule, blob_shapes, in_ranges
from segmenters.metrics import MIN_GT_PIXELS, score_masks
from sim.tasks import OBJECTS
from sim.parts import PART_IDS as SIM_PART_IDS
from sim.defaults import TRAINING_SCENES

TRAIN_SCENES = TRAINING_SCENES
_PART_NAMES = {v: k for k, v in SIM_PART_IDS.items()}


def check_training_scenes(scenes: list[str]) -> list[str]:
    """``segmenters.tools.renders.training_scenes``: held-out scenes (by the loaded scene's name) are refused."""
    from sim.scene_spec import training_scenes

    return training_scenes(scenes)


def fit_report(seg: HSVSegmenter, renders, objects=OBJECTS, stats: bool = False) -> list[str]:
    """Markdown-ish lines: per object and view, frames scored, mean IoU, Dice, false-positive rate."""
    lines = [f"params: {seg.params.source} ({seg.params.digest}); frames: {len(renders)} "
             f"(scenes {', '.join(sorted(set(renders.scene)))}); scored when ground truth >= {MIN_GT_PIXELS} px",
             "", "| object | view | scored | IoU | Dice | absent | FP rate |", "|---|---|---|---|---|---|---|"]
    ious = []
    details = []
    for obj in objects:
        q = Query(obj)
        for view in VIEWS:
            gt = renders.seg(view) == SIM_PART_IDS[obj]
            pred = seg.segment_batch(renders.rgb(view), view, q)
            s, _ = score_masks(pred, gt)
            fmt = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
            lines.append(f"| {obj} | {view} | {s.scored} | {fmt(s.iou)} | {fmt(s.dice)} | {s.absent} | "
                         f"{fmt(s.false_positive_rate)} |")
            if s.iou is not None:
                ious.append(s.iou)
            if stats:
                details += _stats(obj, view, renders, gt, pred)
    lines += ["", f"mean IoU over (object, view): {np.mean(ious):.3f}"]
    return lines + details


def _stats(obj: str, view: str, renders, gt: np.ndarray, pred: np.ndarray) -> list[str]:
    import cv2

    rgb = renders.rgb(view)
    hsv = np.stack([cv2.cvtColor(im, cv2.COLOR_RGB2HSV) for im in rgb])
    out = ["", f"## {obj} / {view}"]
    px = hsv[gt]
    if len(px):
        q = np.percentile(px, [0.5, 5, 50, 95, 99.5], axis=0).astype(int)
        out.append(f"  ground-truth HSV percentiles 0.5/5/50/95/99.5: H {q[:, 0].tolist()} S {q[:, 1].tolist()} "
                   f"V {q[:, 2].tolist()}")
        h, w = gt.shape[1:]
        rows = np.where(gt.any(axis=2))
        cols = np.where(gt.any(axis=1))
        out.append(f"  ground truth lies in rows {rows[1].min() / h:.3f}..{(rows[1].max() + 1) / h:.3f}, "
                   f"cols {cols[1].min() / w:.3f}..{(cols[1].max() + 1) / w:.3f} (fractions, all frames)")
        by_scene = {}
        for s in sorted(set(renders.scene)):
            m = gt[renders.scene == s]
            if m.any():
                r, c = np.where(m.any(axis=0))
                by_scene[s] = (f"rows {r.min() / h:.2f}..{(r.max() + 1) / h:.2f} "
                               f"cols {c.min() / w:.2f}..{(c.max() + 1) / w:.2f}")
        out.append("  per scene: " + "; ".join(f"{k}: {v}" for k, v in by_scene.items()))
        shapes = np.array([b for m in gt if m.sum() >= MIN_GT_PIXELS for b in blob_shapes(m)])
        if len(shapes):
            q = np.percentile(shapes, [0, 5, 50, 95, 100], axis=0)
            out.append(f"  ground-truth blobs 0/5/50/95/100%: area {np.round(q[:, 0], 5).tolist()} "
                       f"aspect {np.round(q[:, 1], 2).tolist()} elongation {np.round(q[:, 2], 2).tolist()}")
    else:
        out.append("  not in view in any frame")
    fp = pred & ~gt
    if fp.any():
        parts = Counter(renders.seg(view)[fp].tolist())
        total = fp.sum()
        out.append("  false-positive pixels by true part: " + ", ".join(
            f"{_PART_NAMES.get(k, k)} {v / total:.0%}" for k, v in parts.most_common(5)) + f" ({total} px)")
    fn = gt & ~pred
    if fn.any():
        out.append(f"  missed pixels: {fn.sum()} of {gt.sum()}; their HSV median "
                   f"{np.median(hsv[fn], axis=0).astype(int).tolist()}")
    return out


# --------------------------------------------------------------------------- search
SEARCH_KEYS = ("rows", "cols", "area", "elongation", "aspect", "context", "dilate")
CONTEXT_RINGS = (2, 3)
CONTEXT_FRACTIONS = (0.3, 0.5, 0.7, 0.9)


def frame_score(pred: np.ndarray, gt: np.ndarray) -> float:
    """Mean over frames of IoU (object in view, >= MIN_GT_PIXELS) and of [mask empty] (object absent)."""
    s, per_iou = score_masks(pred, gt)
    total = np.nansum(per_iou) + (s.absent * (1.0 - s.false_positive_rate) if s.absent else 0.0)
    n = s.scored + s.absent
    return float(total / n) if n else 0.0


def _candidates(gt: np.ndarray, rule: dict, context_hsv) -> dict[str, list]:
    """Candidate values per searchable key, from the ground truth's extents and blob shapes."""
    r3 = lambda v: round(float(v), 3)  # noqa: E731
    present = gt[gt.sum(axis=(1, 2)) >= MIN_GT_PIXELS]
    out: dict[str, list] = {k: [rule.get(k)] for k in SEARCH_KEYS}
    if not len(present):
        return out
    h, w = gt.shape[1:]
    rows = np.where(present.any(axis=(0, 2)))[0]
    cols = np.where(present.any(axis=(0, 1)))[0]
    extents = {"rows": (rows.min() / h, (rows.max() + 1) / h), "cols": (cols.min() / w, (cols.max() + 1) / w)}
    for key, (lo, hi) in extents.items():
        los = [0.0, r3(max(lo - 0.05, 0)), r3(max(lo - 0.02, 0))]
        his = [1.0, r3(min(hi + 0.02, 1)), r3(min(hi + 0.05, 1))]
        out[key] += [[a, b] for a in los for b in his if a < b]
    shapes = np.array([b for m in present for b in blob_shapes(m)])
    for k, key in enumerate(("area", "aspect", "elongation")):
        p = np.percentile(shapes[:, k], [0, 1, 5, 95, 99, 100])
        digits = 5 if key == "area" else 2
        # lows round down and highs up, so that a bound at a percentile keeps the blobs at it
        # (a rounded-down 99th percentile once dropped every switch of scene A)
        down = lambda v: round(float(np.floor(v * 10 ** digits)) / 10 ** digits, digits)  # noqa: E731
        up = lambda v: round(float(np.ceil(v * 10 ** digits - 1e-9)) / 10 ** digits, digits)  # noqa: E731
        los = [0.0, down(p[0] * 0.8), down(p[1]), down(p[2])]
        his = [up(p[5] * 1.25), up(p[4]), up(p[3])]
        out[key] += [None] + [[a, b] for a in los for b in his if a <= b]
    out["context"] += [None] + [{"hsv": context_hsv, "ring": r, "min_fraction": f}
                                for r in CONTEXT_RINGS for f in CONTEXT_FRACTIONS]
    out["dilate"] += [0, 1]
    for key, values in out.items():  # de-duplicate, keep order (the current value first)
        seen, uniq = set(), []
        for v in values:
            tag = repr(v)
            if tag not in seen:
                seen.add(tag)
                uniq.append(v)
        out[key] = uniq
    return out


def search(params: dict, renders, objects=OBJECTS, passes: int = 2, log=print) -> dict:
    """A copy of the params dict with the searchable keys re-fitted on ``renders`` (see module doc)."""
    import copy

    import cv2

    params = copy.deepcopy(params)
    context_hsv = params.get("search", {}).get("context_hsv")
    hsv_frames = {v: np.stack([cv2.cvtColor(im, cv2.COLOR_RGB2HSV) for im in renders.rgb(v)]) for v in VIEWS}
    for obj in objects:
        for view in VIEWS:
            entry = params["objects"][obj][view]
            rules = list(entry) if isinstance(entry, list) else [entry]
            gt = renders.seg(view) == SIM_PART_IDS[obj]
            hsv = hsv_frames[view]
            for k in range(len(rules)):
                where = f"objects.{obj}.{view}" + (f"[{k}]" if len(rules) > 1 else "")
                others = np.zeros(gt.shape, dtype=bool)  # what the other rules of the union give
                for j, d in enumerate(rules):
                    if j != k:
                        r = _rule(d, where)
                        others |= np.stack([apply_rule(im, r) for im in hsv])
                rule = rules[k]
                base = _rule(rule, where)
                colour = np.stack([in_ranges(im, base.ranges) for im in hsv])

                def score(d: dict) -> float:
                    r = _rule({key: v for key, v in d.items() if v is not None}, where)
                    pred = np.stack([apply_rule(hsv[i], r, colour=colour[i]) for i in range(len(hsv))])
                    return frame_score(pred | others, gt)

                context = context_hsv or (rule.get("context") or {}).get("hsv")
                cands = _candidates(gt, rule, context)
                best = start = score(rule)
                for _ in range(passes):
                    moved = False
                    for key in SEARCH_KEYS:
                        for value in cands[key]:
                            if key == "context" and value is not None and value.get("hsv") is None:
                                continue
                            trial = {**rule, key: value}
                            got = score(trial)
                            if got > best + 1e-6:
                                best, rule, moved = got, trial, True
                    if not moved:
                        break
                rules[k] = {key: v for key, v in rule.items() if v is not None}
                log(f"{where:32s} frame score {start:.3f} -> {best:.3f}")
            params["objects"][obj][view] = rules if isinstance(entry, list) else rules[0]
    return params


def format_params(d: dict) -> str:
    """JSON with one line per rule entry (lists of numbers stay on one line)."""
    import json

    def dump(v, depth: int) -> str:
        if isinstance(v, dict) and depth < 4:
            pad = " " * (depth + 1)
            items = [f"{pad}{json.dumps(k)}: {dump(x, depth + 1)}" for k, x in v.items()]
            return "{\n" + ",\n".join(items) + "\n" + " " * depth + "}"
        if isinstance(v, list) and v and all(isinstance(x, str) for x in v):
            pad = " " * (depth + 1)
            return "[\n" + ",\n".join(pad + json.dumps(x) for x in v) + "\n" + " " * depth + "]"
        return json.dumps(v)

    return dump(d, 0) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m segmenters.tools.hsv_fit", description=__doc__.split("\n")[0])
    ap.add_argument("--params", default=str(DEFAULT_PARAMS),
                    help="HSV parameter file (default: segmenters/hsv_params.json)")
    ap.add_argument("--scenes", default=",".join(TRAIN_SCENES), help="training scenes, comma-separated (not D)")
    ap.add_argument("--n", type=int, default=60, help="states per scene (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=1, help="render seed (default: %(default)s; the benchmark uses 0)")
    ap.add_argument("--objects", default=",".join(OBJECTS), help="objects, comma-separated")
    ap.add_argument("--stats", action="store_true", help="also print tuning statistics per object and view")
    ap.add_argument("--data", help="fit and score on this data set's demonstration frames (its training scenes, "
                    "re-rendered with ground truth; a calvin_env data set in calvin_env) instead of aimed renders")
    ap.add_argument("--search", action="store_true", help="re-fit the filters by coordinate search (see above)")
    ap.add_argument("--write", help="with --search: write the fitted parameters to this file")
    args = ap.parse_args(argv)
    try:
        scenes = check_training_scenes([s for s in args.scenes.split(",") if s])
        objects = [o for o in args.objects.split(",") if o]
        bad = [o for o in objects if o not in OBJECTS]
        if bad:
            raise ValueError(f"unknown object(s) {', '.join(bad)}; choose from: {', '.join(OBJECTS)}")
        seg = HSVSegmenter(params=args.params)
    except ValueError as e:
        ap.error(str(e))
    from segmenters.tools.renders import load_demo_states, load_renders

    renders = (load_demo_states(args.data, scenes, args.n, args.seed) if args.data
               else load_renders(scenes, args.n, args.seed))
    if args.search:
        import json

        params = json.loads(Path(args.params).read_text())
        fitted = search(params, renders, objects)
        fitted.setdefault("provenance", {})["search"] = (
            f"python -m segmenters.tools.hsv_fit --search on scenes {','.join(scenes)}, {args.n} states each, "
            f"seed {args.seed}" + (f", demonstration frames of {args.data}" if args.data else ""))
        HSVParams.from_dict(fitted, "<fitted>")  # validate before writing
        if args.write:
            out = Path(args.write)
            from sim.cache import atomic_write_text

            atomic_write_text(out, format_params(fitted))
            print(f"wrote {out}")
            seg = HSVSegmenter(params=str(out))
        else:
            print(json.dumps(fitted, indent=1))
            return 0
    print("\n".join(fit_report(seg, renders, objects, stats=args.stats)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
