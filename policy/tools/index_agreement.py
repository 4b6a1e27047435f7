"""python -m policy.tools.index_agreement: how far a segmenter's mask index agrees with another's (the oracle's).

    python -m policy.tools.index_agreement --segmenter hsv --reference oracle --tasks open_drawer,turn_on_led

The search compares live masks with the index's masks of the demonstrations, so a segmenter's
errors on the demonstration frames shape every match. Per task and view, over the frames of the
task's windows in both indexes (the same data set, so the same frames): frames where the
segmenter's mask is empty and the reference's is not, frames with IoU below 0.5, and the mean IoU
(two empty masks agree). Builds either index when missing (policy.index.build_index). Writes a
Markdown table to ``--out`` (default: print it).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import numpy as np
from sim.defaults import DEFAULT_DATA

VIEWS = ("static", "gripper")


def _bits(a: np.ndarray) -> np.ndarray:
    return np.unpackbits(np.ascontiguousarray(a).view(np.uint8), axis=1)


def agreement(index, reference, task: str) -> dict[str, dict[str, float]]:
    """Per view: frames, frames empty here and not in ``reference``, frames with IoU < 0.5, mean IoU."""
    windows = index.windows_for(task)
    if not windows:
        raise ValueError(f"task {task!r} has no window in {index.folder}")
    rows = np.concatenate([np.arange(index.windows[i].row, index.windows[i].row + index.windows[i].length)
                           for i in windows])
    out = {}
    for v in VIEWS:
        a, b = _bits(getattr(index, f"{v}_bits")[rows]), _bits(getattr(reference, f"{v}_bits")[rows])
        inter, union = (a & b).sum(1), (a | b).sum(1)
        iou = np.where(union > 0, inter / np.maximum(union, 1), 1.0)
        out[v] = {"frames": int(len(rows)), "empty": int(((a.sum(1) == 0) & (b.sum(1) > 0)).sum()),
                  "below_half": int((iou < 0.5).sum()), "mean_iou": float(iou.mean())}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.index_agreement", description=__doc__.split("\n\n")[0])
    ap.add_argument("--segmenter", default="hsv", help="the index's segmenter spec (default: %(default)s)")
    ap.add_argument("--reference", default="oracle", help="the reference index's segmenter (default: %(default)s)")
    ap.add_argument("--tasks", default="all", help="comma-separated tasks (default: all)")
    ap.add_argument("--data", default=DEFAULT_DATA, help="the data set (default: %(default)s)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", help="write the Markdown table here (default: print it)")
    args = ap.parse_args(argv)
    from policy.index import MaskIndex, build_index
    from sim.tasks import TASKS, check_task

    try:
        tasks = (list(TASKS) if args.tasks == "all"
                 else [check_task(t.strip()) for t in args.tasks.split(",") if t.strip()])
        if not Path(args.data).is_dir():
            raise ValueError(f"--data {args.data}: no such folder (build it with python -m sim.demos.collect)")
        ix = MaskIndex(build_index(args.data, args.segmenter, tasks=tasks, workers=args.workers).folder)
        ref = MaskIndex(build_index(args.data, args.reference, tasks=tasks, workers=args.workers).folder)
        rows = [(t, agreement(ix, ref, t)) for t in tasks if ix.windows_for(t)]
    except ValueError as e:
        ap.error(str(e))
    cmd = "python -m policy.tools.index_agreement " + shlex.join(argv if argv is not None else sys.argv[1:])
    lines = [f"Made by `{cmd.strip()}`: {args.segmenter}'s masks of the demonstration frames of `{args.data}` "
             f"against {args.reference}'s, per task and view: frames where {args.segmenter}'s mask is empty and "
             f"{args.reference}'s is not / frames with IoU < 0.5 / mean IoU, over the task's frames.", "",
             "| task | frames | static: empty / IoU < 0.5 / mean IoU | gripper: empty / IoU < 0.5 / mean IoU |",
             "|---|---|---|---|"]
    for t, a in rows:
        cells = [f"{a[v]['empty']} / {a[v]['below_half']} / {a[v]['mean_iou']:.3f}" for v in VIEWS]
        lines.append(f"| {t} | {a['static']['frames']} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    if args.out:
        from sim.cache import atomic_write_text

        atomic_write_text(Path(args.out), text)
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
