"""python -m segmenters.tools.grounded_boxmask: the box-to-mask ways of ``segmenters.box_mask``
compared on the ground-truth boxes of rendered scenes A-C (never D): IoU per object and view, and
milliseconds per mask; the measurement that picked grounded's default way per view.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Sequence

import numpy as np

from segmenters.box_mask import BOX_MASKS, BoxToMask, mask_box


# ------------------------------------------------------------------------------ measurement
def compare(renders, ways: Sequence[str] = BOX_MASKS, objects=None, fastsam_weights: str = "sim") -> dict:
    """IoU of each way's mask from the ground-truth box, per view and object (frames with >= 10
    ground-truth pixels), and ms per mask: ``{way: {view: {"iou": {object: mean}, "macro": m, "ms": t,
    "frames": n}}}``."""
    from segmenters.metrics import MIN_GT_PIXELS, iou
    from sim.tasks import OBJECTS
    from sim.parts import PART_IDS as SIM_PART_IDS

    if set(renders.scene) & {"D"}:
        raise ValueError("grounded_boxmask.compare: scene D is held out; measure on A-C renders only")
    objects = tuple(objects or OBJECTS)
    out: dict = {}
    for way in ways:
        fn = BoxToMask(way, fastsam_weights)
        out[way] = {}
        for view in ("static", "gripper"):
            rgb, seg = renders.rgb(view), renders.seg(view)
            if way == "fastsam":
                fn(rgb[0], view, [0, 0, 8, 8])  # load and warm up outside the timing
            per_obj, spent, calls = {}, 0.0, 0
            for obj in objects:
                scores = []
                for i in range(len(rgb)):
                    gt = seg[i] == SIM_PART_IDS[obj]
                    if gt.sum() < MIN_GT_PIXELS:
                        continue
                    t0 = time.perf_counter()
                    pred = fn(rgb[i], view, mask_box(gt))
                    spent += time.perf_counter() - t0
                    calls += 1
                    scores.append(float(iou(pred, gt)))
                per_obj[obj] = round(float(np.mean(scores)), 3) if scores else None
            vals = [v for v in per_obj.values() if v is not None]
            out[way][view] = {"iou": per_obj, "macro": round(float(np.mean(vals)), 3) if vals else None,
                              "ms": round(1000.0 * spent / max(calls, 1), 2), "frames": calls}
    return out


def format_table(result: dict) -> str:
    ways = list(result)
    lines = []
    for view in ("static", "gripper"):
        objs = list(next(iter(result.values()))[view]["iou"])
        lines.append(f"\n{view}: IoU from the ground-truth box (A-C)")
        lines.append("| object | " + " | ".join(ways) + " |")
        lines.append("|---|" + "---|" * len(ways))
        for o in objs:
            lines.append(f"| {o} | " + " | ".join(f"{result[w][view]['iou'][o]}" for w in ways) + " |")
        lines.append("| **macro** | " + " | ".join(f"**{result[w][view]['macro']}**" for w in ways) + " |")
        lines.append("| ms / mask | " + " | ".join(f"{result[w][view]['ms']}" for w in ways) + " |")
    return "\n".join(lines)


def training_scenes(text: str) -> list[str]:
    """The scenes of a ``--scenes`` list for a measurement on training scenes: scene D (held out) and
    unknown scenes are refused, naming the valid ones."""
    from sim.scene_spec import training_scenes as check

    return check(text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="A,B,C", help="training scenes only (D is refused)")
    ap.add_argument("--n", type=int, default=80, help="states per scene")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ways", default=",".join(BOX_MASKS))
    ap.add_argument("--fastsam-weights", default="sim")
    ap.add_argument("--json", default="", help="also write the numbers here")
    args = ap.parse_args(argv)
    try:
        scenes = training_scenes(args.scenes)
    except ValueError as e:
        ap.error(str(e))
    import torch

    torch.set_num_threads(1)
    from segmenters.tools.renders import load_renders

    renders = load_renders(scenes, args.n, seed=args.seed)
    result = compare(renders, [w.strip() for w in args.ways.split(",")], fastsam_weights=args.fastsam_weights)
    print(format_table(result))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"command": sys.argv, "scenes": scenes, "n": args.n, "seed": args.seed, "result": result}, f,
                      indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
