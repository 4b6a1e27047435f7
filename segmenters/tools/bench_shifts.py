"""python -m segmenters.tools.bench_shifts: mask quality of every segmenter under every visual shift.

    python -m segmenters.tools.bench_shifts [--segmenters hsv,fastsam,grounded,oracle] [--shifts all]
                                            [--scene D] [--layouts "sim/layouts/*.json"] [--n 40] \
[--out results/shifts.md]

The aimed benchmark states of the unseen scene (segmenters.tools.renders, seed 0), rendered clean
and under each shift of sim/shifts at severities 1 and 2 (the same states; the shift's noise seeded
per state), every object of interest queried in both views; and each generated layout of ``--layouts``
(a scene file, rendered clean: the parts moved, other block sizes and woods) as rows ``layout <name>``,
its robustness against the scene's clean IoU. Per segmenter, shift and severity:
macro IoU per view (objects weighted equally, frames whose ground truth has at least 10 pixels)
and robustness, IoU under the shift over clean IoU. Each (segmenter, shift) result is kept in
``<out stem>/masks/<segmenter>__<shift>.json`` with the identity of its renders and segmenter, so a
rerun computes only what is missing or stale. Writes the mask section of ``--out`` (between its
markers), ``<out stem>/masks.json`` and a heat map (``<out stem>/masks_heatmap.png``).
"""

from __future__ import annotations

import argparse
import glob
import json
import shlex
import sys
from pathlib import Path

import numpy as np

BEGIN, END = "<!-- segmenters.tools.bench_shifts: begin -->", "<!-- segmenters.tools.bench_shifts: end -->"


def _macro_iou(scores_view: dict) -> float | None:
    vals = [s["iou"] for s in scores_view.values() if s["iou"] is not None]
    return float(np.mean(vals)) if vals else None


def measure(spec: str, shift: str, scene: str, n: int, seed: int = 0) -> dict:
    from segmenters.registry import from_spec
    from segmenters.tools.bench import evaluate
    from segmenters.tools.renders import load_renders

    renders = load_renders([scene], n, seed, shift=shift)
    seg = from_spec(spec)
    scores, ms, _ = evaluate(seg, renders)
    group = scores[scene]
    return {"segmenter": seg.label(), "spec": spec, "identity": seg.identity(), "shift": shift, "scene": scene,
            "n": n, "seed": seed, "renders": renders.digest(),
            "iou": {v: _macro_iou(group[v]) for v in group},
            "per_object": {v: {o: s["iou"] for o, s in group[v].items()} for v in group}, "ms": ms}


def table(results: dict, shifts: list[str], segs: list[str]) -> str:
    lines = ["| shift | " + " | ".join(f"{s} static / gripper" for s in segs) + " |",
             "|---|" + "---|" * len(segs)]
    for sh in shifts:
        cells = []
        for s in segs:
            r = results.get((s, sh))
            cells.append("-" if r is None else f"{r['iou']['static']:.3f} / {r['iou']['gripper']:.3f}"
                         + ("" if sh == "clean" else f" ({_rob(results, s, sh)})"))
        lines.append(f"| {sh} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _rob(results: dict, seg: str, shift: str) -> str:
    r, c = results.get((seg, shift)), results.get((seg, "clean"))
    if r is None or c is None:
        return "-"
    both = [r["iou"][v] / c["iou"][v] for v in ("static", "gripper") if c["iou"][v]]
    return f"x{np.mean(both):.2f}" if both else "-"


def heatmap(results: dict, shifts: list[str], segs: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [sh for sh in shifts if sh != "clean"]
    m = np.full((len(rows), len(segs)), np.nan)
    for i, sh in enumerate(rows):
        for j, s in enumerate(segs):
            r, c = results.get((s, sh)), results.get((s, "clean"))
            if r and c:
                m[i, j] = np.nanmean([r["iou"][v] / c["iou"][v] for v in ("static", "gripper") if c["iou"][v]])
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(segs), 0.9 + 0.32 * len(rows)))
    im = ax.imshow(m, vmin=0, vmax=1.1, cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(len(segs)), segs, fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=7)
    for i in range(len(rows)):
        for j in range(len(segs)):
            if np.isfinite(m[i, j]):
                ax.text(j, i, f"{m[i, j]:.2f}", ha="center", va="center", fontsize=6)
    fig.colorbar(im, ax=ax, label="IoU under shift / clean IoU (mean of views)")
    ax.set_title("mask robustness, unseen scene", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog="python -m segmenters.tools.bench_shifts", description=__doc__.split("\n\n")[0])
    ap.add_argument("--segmenters", default="hsv,fastsam,grounded,oracle",
                    help="comma-separated specs (default: %(default)s)")
    ap.add_argument("--shifts", default="all",
                    help="comma-separated shift names, each at both severities (default: all)")
    ap.add_argument("--scene", default="D", help="scene of the renders (default: %(default)s, the unseen one)")
    ap.add_argument("--layouts", default="sim/layouts/*.json",
                    help="scene files measured clean as layout rows (a glob or comma-separated paths; 'none' for none)")
    ap.add_argument("--n", type=int, default=40, help="states (default: %(default)s)")
    ap.add_argument("--out", default="results/shifts.md", help="report with the markers (default: %(default)s)")
    args = ap.parse_args(argv)
    from segmenters.registry import from_spec
    from sim.cache import atomic_write_text, insert_between_markers
    from sim.scene_spec import load_scene
    from sim.shift_spec import CLEAN, SEVERITIES, list_shifts, load_shift

    try:
        specs = [s.strip() for s in args.segmenters.split(",") if s.strip()]
        labels = {s: from_spec(s).label() for s in specs}
        names = [n for n in list_shifts() if n != CLEAN] if args.shifts == "all" else \
            [s.strip() for s in args.shifts.split(",") if s.strip()]
        for n in names:
            load_shift(n)
        if args.n < 1:
            raise ValueError(f"--n must be >= 1, got {args.n}")
        layouts = [] if args.layouts == "none" else sorted(
            {x for part in args.layouts.split(",") if part.strip()
             for x in (glob.glob(part.strip()) or [part.strip()])})
        for lay in layouts:
            load_scene(lay)
    except (ValueError, FileNotFoundError) as e:
        ap.error(str(e))
    shifts = [CLEAN] + [f"{n}:{s}" for n in names for s in SEVERITIES]
    # (row, scene, shift): the shifts in --scene, then each layout clean
    cases = [(sh, args.scene, sh) for sh in shifts] + [(f"layout {Path(lay).stem}", lay, CLEAN) for lay in layouts]
    out = Path(args.out)
    store = out.with_suffix("") / "masks"
    store.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    from segmenters.tools.bench import slug
    from segmenters.tools.renders import load_renders

    results: dict = {}
    bar = tqdm(total=len(cases) * len(specs), desc="masks under shifts", unit="pair")
    for row, scene, sh in cases:
        digest = load_renders([scene], args.n, 0, shift=sh).digest()
        for spec in specs:
            path = store / f"{slug(labels[spec])}__{slug(row)}.json"
            kept = json.loads(path.read_text()) if path.is_file() else None
            if not (kept and kept["renders"] == digest
                    and kept["identity"] == json.loads(json.dumps(from_spec(spec).identity(), default=str))):
                kept = measure(spec, sh, scene, args.n)
                atomic_write_text(path, json.dumps(kept, indent=1, default=str) + "\n")
            results[(labels[spec], row)] = kept
            bar.update(1)
    bar.close()
    rows = [row for row, _, _ in cases]
    segs = [labels[s] for s in specs]
    png = out.with_suffix("") / "masks_heatmap.png"
    heatmap(results, rows, segs, png)
    cmd = "python -m segmenters.tools.bench_shifts " + shlex.join(argv)
    text = (f"## Masks under visual shifts\n\nCommand: `{cmd}`. The {args.n} aimed benchmark states of scene "
            f"{args.scene} (seed 0), clean and under each shift of sim/shifts at severities 1 and 2; macro IoU per "
            f"view, static / gripper, over the objects of interest; in brackets the robustness, IoU under the shift "
            f"over clean IoU (mean of the views)"
            + (f"; `layout <name>`: the same number of aimed states in each layout of `{args.layouts}`, clean, "
               f"against scene {args.scene}'s clean IoU" if layouts else "")
            + ". Nothing was tuned on these renders. Per-object IoU: "
            f"`{store}/`.\n\n" + table(results, rows, segs)
            + f"\n![robustness heat map]({png.relative_to(out.parent) if png.is_relative_to(out.parent) else png})\n")
    insert_between_markers(out, text, BEGIN, END, title="# Visual shifts")
    atomic_write_text(out.with_suffix("") / "masks.json", json.dumps(
        {"masks": [{**r, "key": [k[0], k[1]]} for k, r in results.items()]}, indent=1, default=str))
    print(f"wrote {out}, {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
