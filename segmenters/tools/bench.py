"""Mask-quality benchmark: every segmenter against ground truth on one fixed, seeded render set.

    python -m segmenters.tools.bench --segmenters hsv,oracle --out results/segmentation.md

For each segmenter: IoU and Dice per object, view and scene (scene D, held out from tuning,
reported apart from A-C), the false-positive rate on frames where the object is absent,
milliseconds per image (one ``segment`` call, as the policy makes it), and how often each
block-choice rule (segmenters.block_choice) picks the block a block-free task is about. Each
segmenter's numbers go to ``<out dir>/segmentation/<segmenter>.json``; the Markdown report is
rebuilt from every JSON there made on the same render set, so a later backend adds its rows by
running the same command with ``--segmenters NAME`` (old rows stay). A figure per
non-privileged segmenter shows typical failures (image, ground truth, prediction).

Render set: ``--n`` states per scene (see segmenters.tools.renders), seed ``--seed``; first frames
of the block-free tasks: ``--first-steps`` per task and scene. Renders are cached on disk.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from segmenters.base import VIEWS, Query, Segmenter
from segmenters.block_choice import RULES, block_masks, choose_from_masks
from segmenters.metrics import MIN_GT_PIXELS, score_masks
from sim.tasks import OBJECTS
from sim.parts import PART_IDS as SIM_PART_IDS
from segmenters.registry import describe, from_spec, list_segmenters
from sim.defaults import DEFAULT_DATA, TRAINING_SCENES

TRAIN_SCENES = TRAINING_SCENES
HELD_OUT = ("D",)
FORMAT = 1


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "-", text.replace("(privileged)", "")).strip("-").lower()


def _extras(renders, view: str, index=None) -> dict[str, np.ndarray]:
    seg = renders.seg(view)
    return {"seg": seg if index is None else seg[index]}


def evaluate(segmenter: Segmenter, renders, objects=OBJECTS) -> tuple[dict, dict, dict]:
    """(scores, ms per image, per-frame IoU): scores[group][view][object] -> MaskScores dict, where
    group is a scene name, "A-C" or "D"; per-frame IoU [view][object] -> (N,) with NaN where not scored."""
    groups = {s: renders.scene == s for s in sorted(set(renders.scene))}
    train = np.isin(renders.scene, TRAIN_SCENES)
    held = np.isin(renders.scene, HELD_OUT)
    if train.any():
        groups["A-C"] = train
    if held.any():
        groups["D"] = held
    scores: dict = {g: {v: {} for v in VIEWS} for g in groups}
    ms: dict = {}
    per_frame: dict = {v: {} for v in VIEWS}
    for view in VIEWS:
        rgb, seg = renders.rgb(view), renders.seg(view)
        spent, calls = 0.0, 0
        for obj in objects:
            q = Query(obj)
            pred = np.zeros(seg.shape, dtype=bool)
            for i in range(len(rgb)):
                t0 = time.perf_counter()
                pred[i] = segmenter.segment(rgb[i], view, q, {"seg": seg[i]})
                spent += time.perf_counter() - t0
                calls += 1
            gt = seg == SIM_PART_IDS[obj]
            for g, sel in groups.items():
                scores[g][view][obj] = score_masks(pred[sel], gt[sel])[0].as_dict()
            per_frame[view][obj] = (score_masks(pred, gt)[1], pred)
        ms[view] = 1000.0 * spent / max(calls, 1)
    return scores, ms, per_frame


def evaluate_block_choice(segmenter: Segmenter, first_steps: dict) -> dict:
    """accuracy[group][task][rule]: share of first frames where the rule picks the task's block."""
    out: dict = {}
    for task, r in first_steps.items():
        picks = {rule: [] for rule in RULES}
        for i in range(len(r)):
            static = block_masks(segmenter, r.rgb_static[i], "static", task, extras={"seg": r.seg_static[i]})
            gripper = block_masks(segmenter, r.rgb_gripper[i], "gripper", task, extras={"seg": r.seg_gripper[i]})
            for rule in RULES:
                picks[rule].append(choose_from_masks(rule, task, gripper, static))
        truth = np.asarray(r.aim)
        for group, scenes in (("A-C", TRAIN_SCENES), ("D", HELD_OUT)):
            sel = np.isin(r.scene, scenes)
            if sel.any():
                out.setdefault(group, {})[task] = {
                    "n": int(sel.sum()),
                    **{rule: float(np.mean(np.asarray(p)[sel] == truth[sel])) for rule, p in picks.items()}}
    return out


# ----------------------------------------------------------------------------- figure
def _overlay(rgb: np.ndarray, mask: np.ndarray, color) -> np.ndarray:
    out = rgb.astype(float) * 0.45
    out[mask] = 0.35 * rgb[mask] + 0.65 * np.asarray(color, float)
    return out.astype(np.uint8)


def pick_examples(renders, per_frame: dict, k_fail: int = 9, k_fp: int = 3) -> list[tuple[str, str, int, str]]:
    """(view, object, frame, kind) examples of typical failures: per object and view, the median
    frame among those with IoU < 0.5 (else the worst frame, if under 0.95), the ``k_fail`` objects
    and views with the most such frames; then the ``k_fp`` largest false positives on absent frames."""
    out = []
    for view in VIEWS:
        for obj in OBJECTS:
            ious, pred = per_frame[view][obj]
            scored = np.where(~np.isnan(ious))[0]
            if not len(scored):
                continue
            bad = scored[ious[scored] < 0.5]
            if len(bad):
                order = bad[np.argsort(ious[bad])]
                out.append((len(bad), view, obj, int(order[len(order) // 2]), f"typical failure (1 of {len(bad)})"))
            elif ious[scored].min() < 0.95:
                out.append((0, view, obj, int(scored[np.argmin(ious[scored])]), "worst frame"))
    out = [x[1:] for x in sorted(out, key=lambda x: -x[0])[:k_fail]]
    fps = []
    for view in VIEWS:
        for obj in OBJECTS:
            _, pred = per_frame[view][obj]
            gt = renders.seg(view) == SIM_PART_IDS[obj]
            absent = np.where(~gt.any(axis=(1, 2)) & pred.any(axis=(1, 2)))[0]
            if len(absent):
                areas = pred[absent].sum(axis=(1, 2))
                fps.append((int(areas.max()), view, obj, int(absent[np.argmax(areas)])))
    for _, view, obj, i in sorted(fps, reverse=True)[:k_fp]:
        out.append((view, obj, i, "false positive (object absent)"))
    return out


def failure_figure(path: Path, label: str, renders, per_frame: dict, max_examples: int = 12) -> int:
    """PNG of failure examples, two per row: image | ground truth | prediction. Returns the count."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    examples = pick_examples(renders, per_frame, k_fail=max_examples - 3, k_fp=3)
    if not examples:
        return 0
    rows = (len(examples) + 1) // 2
    fig, axes = plt.subplots(rows, 6, figsize=(12, 2.2 * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for k, (view, obj, i, kind) in enumerate(examples):
        ious, pred = per_frame[view][obj]
        rgb = renders.rgb(view)[i]
        gt = renders.seg(view)[i] == SIM_PART_IDS[obj]
        iou = "" if np.isnan(ious[i]) else f" IoU {ious[i]:.2f}"
        ax = axes[k // 2, 3 * (k % 2):3 * (k % 2) + 3]
        ax[0].imshow(rgb, interpolation="nearest")
        ax[0].set_title(f"{renders.scene[i]} {view} #{i}\n{kind}", fontsize=7)
        ax[1].imshow(_overlay(rgb, gt, (0, 255, 0)), interpolation="nearest")
        ax[1].set_title(f"ground truth: {obj}", fontsize=7)
        ax[2].imshow(_overlay(rgb, pred[i], (255, 0, 255)), interpolation="nearest")
        ax[2].set_title(f"{label}{iou}", fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    from sim.cache import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=72)
    plt.close(fig)
    return len(examples)


# ----------------------------------------------------------------------------- report
def _fmt(v, digits=3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _macro(scores_view: dict, key: str = "iou") -> float | None:
    vals = [s[key] for s in scores_view.values() if s[key] is not None]
    return float(np.mean(vals)) if vals else None


def _fp(scores_view: dict) -> float | None:
    vals = [s["false_positive_rate"] for s in scores_view.values() if s["false_positive_rate"] is not None]
    return float(np.mean(vals)) if vals else None


def render_report(results: list[dict], render_info: dict, stale: list[str]) -> str:
    """The Markdown of results/segmentation.md from the per-segmenter JSON records."""
    L = ["# Segmentation: mask quality against ground truth", ""]
    cmds = sorted({r["command"] for r in results})
    L += ["Made by (each segmenter's rows by the command that made them; re-running it adds or replaces rows):", ""]
    L += [f"    {c}" for c in cmds] + [""]
    ri = render_info
    if ri.get("states") == "demos":
        states = (f"Render set: {ri['n_per_scene']} frames per scene in {', '.join(ri['scenes'])} (seed {ri['seed']}; "
                  f"renders {ri['renders_digest']}), drawn from the annotated windows of the demonstrations of "
                  f"`{ri['data']}` (A-C from training/, D from validation/) and re-rendered from their recorded "
                  f"robot_obs and scene_obs with ground truth: the states a policy meets, grasp and carry close-ups "
                  f"included, both cameras at their native 200 x 200 and 84 x 84. Nothing was tuned on them. The HSV "
                  f"parameters were tuned on other renders (seed 1) of A-C; ")
    else:
        states = (f"Render set: {ri['n_per_scene']} states per scene in {', '.join(ri['scenes'])} (seed {ri['seed']}; "
                  f"renders {ri['renders_digest']}): random resets with the robot's TCP put 10-28 cm above an "
                  f"object of interest (cycling through {', '.join(OBJECTS)}, and one in ten at the neutral pose), "
                  f"both cameras at their native 200 x 200 and 84 x 84. The HSV parameters were tuned on a different "
                  f"render set (seed 1) of A-C; ")
    if ri.get("shift"):
        states = (f"**Visual shift {ri['shift']['name']}** "
                  f"(sim/shifts; settings {json.dumps(ri['shift']['settings'])}) "
                  f"on every render, as the live cameras would see it. ") + states
    L += [states + f"**scene D is held out** and reported apart. IoU and Dice are means over "
          f"frames whose ground truth has at least {MIN_GT_PIXELS} pixels; *FP* is the share of frames without "
          f"the object where the mask is not empty; *ms* is one `segment` call on one image (this machine's "
          f"CPU, shared, single process). Macro means average the objects equally. Rows marked "
          f"**(privileged)** read the simulator's ground truth and are upper bounds, not methods.", ""]
    L += ["## Summary", "",
          "| segmenter | IoU static A-C | IoU static D | IoU gripper A-C | IoU gripper D | Dice static D | "
          "Dice gripper D | FP A-C | FP D | ms static | ms gripper |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        s = r["scores"]
        g = lambda grp, view, key="iou": _macro(s[grp][view], key) if grp in s else None  # noqa: E731
        def fp(grp):
            vals = [v for v in (_fp(s[grp]["static"]), _fp(s[grp]["gripper"])) if v is not None] if grp in s else []
            return float(np.mean(vals)) if vals else None
        L.append(f"| {r['label']} | {_fmt(g('A-C', 'static'))} | {_fmt(g('D', 'static'))} | "
                 f"{_fmt(g('A-C', 'gripper'))} | {_fmt(g('D', 'gripper'))} | {_fmt(g('D', 'static', 'dice'))} | "
                 f"{_fmt(g('D', 'gripper', 'dice'))} | {_fmt(fp('A-C'))} | {_fmt(fp('D'))} | "
                 f"{r['ms_per_image']['static']:.2f} | {r['ms_per_image']['gripper']:.2f} |")
    L += ["", "## Per object (IoU A-C / D; Dice D; FP A-C / D)", ""]
    for view in VIEWS:
        L += [f"### {view} view", "", "| object | " + " | ".join(r["label"] for r in results) + " |",
              "|---|" + "---|" * len(results)]
        for obj in OBJECTS:
            cells = []
            for r in results:
                a = r["scores"].get("A-C", {}).get(view, {}).get(obj) or {}
                d = r["scores"].get("D", {}).get(view, {}).get(obj) or {}
                cells.append(f"{_fmt(a.get('iou'), 2)} / {_fmt(d.get('iou'), 2)}; {_fmt(d.get('dice'), 2)}; "
                             f"FP {_fmt(a.get('false_positive_rate'), 2)} / {_fmt(d.get('false_positive_rate'), 2)}")
            L.append(f"| {obj} | " + " | ".join(cells) + " |")
        L.append("")
    first = results[0]["scores"]
    scenes = sorted(k for k in first if k != "A-C")  # the group "D" is the scene D
    L += ["## Per scene (macro IoU over objects, static / gripper)", "",
          "| segmenter | " + " | ".join(scenes) + " |", "|---|" + "---|" * len(scenes)]
    for r in results:
        L.append(f"| {r['label']} | " + " | ".join(
            f"{_fmt(_macro(r['scores'][sc]['static']), 2)} / {_fmt(_macro(r['scores'][sc]['gripper']), 2)}"
            if sc in r["scores"] else "-" for sc in scenes) + " |")
    n_first = ri.get("first_steps", 0)
    if n_first and any(r.get("block_choice") for r in results):
        L += ["", "## Which block? (tasks that name no block)", "",
              f"Share of first frames where the rule picks the block the task is about; {n_first} frames per task "
              "and scene. place_in_* and stack_block: a block in the hand above the table (as after a lift in "
              "CALVIN's chains); unstack_block: one block on another on the table, the robot free (neutral pose or "
              "above the table); push_into_drawer: drawer open, exactly one block on the table. Rules: "
              "`paper` = largest in the gripper view; `gripper_then_static` = the same, else largest in the static "
              "view; `centre` = most mask weight near the point between the fingers; `task_aware` = `centre` for "
              "place/stack, the top of a stack for unstack, the largest block on the table for push_into_drawer "
              "(segmenters/block_choice.py).", ""]
        rules = list(RULES)
        for group in ("A-C", "D"):
            L += [f"### {group}", "", "| segmenter | task | n | " + " | ".join(rules) + " |",
                  "|---|---|---|" + "---|" * len(rules)]
            for r in results:
                for task, row in r.get("block_choice", {}).get(group, {}).items():
                    L.append(f"| {r['label']} | {task} | {row['n']} | "
                             + " | ".join(f"{row[x]:.2f}" for x in rules) + " |")
                mean = {x: np.mean([row[x] for row in r.get("block_choice", {}).get(group, {}).values()] or [np.nan])
                        for x in rules}
                if r.get("block_choice", {}).get(group):
                    L.append(f"| {r['label']} | **all five** | | "
                             + " | ".join(f"**{mean[x]:.2f}**" for x in rules) + " |")
            L.append("")
    figs = [r for r in results if r.get("figure")]
    if figs:
        L += ["## Examples of failures", "",
              "Each example: image | ground truth (green) | prediction (magenta). For the 9 (object, view) pairs "
              "with the most frames under IoU 0.5, the median such frame (a typical failure, not the worst); then "
              "the 3 largest masks on frames where the object is absent.", ""]
        for r in figs:
            L += [f"{r['label']}: `{r['figure']}`", "", f"![{r['label']} failures]({r['figure']})", ""]
    if stale:
        L += ["## Not shown", "", "JSON records made on another render set (re-run their command to refresh): "
              + ", ".join(stale), ""]
    L += ["Per-scene, per-object numbers for every segmenter: the JSON files next to the figures.", ""]
    return "\n".join(L)


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    from sim.cache import atomic_write_text

    atomic_write_text(path, text)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog="python -m segmenters.tools.bench", description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="segmenters:\n" + "\n".join(describe(n) for n in list_segmenters()))
    ap.add_argument("--segmenters", default="hsv,oracle",
                    help="comma-separated specs NAME[:OPTION=VALUE...] (default: %(default)s)")
    ap.add_argument("--out", default=None, help="report path (default: results/segmentation.md, with --states "
                                                "demos results/segmentation_demos.md)")
    ap.add_argument("--scenes", default="A,B,C,D", help="scenes (default: %(default)s)")
    ap.add_argument("--n", type=int, default=80, help="states per scene (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="render seed (default: %(default)s)")
    ap.add_argument("--states", default="aimed", choices=("aimed", "demos"),
                    help="aimed: random resets with the gripper aimed at each object (results/segmentation.md); "
                         "demos: frames of the data set's demonstrations re-rendered (results/segmentation_demos.md)")
    ap.add_argument("--data", default=DEFAULT_DATA, help="--states demos: the data set (default: %(default)s)")
    ap.add_argument("--first-steps", type=int, default=None,
                    help="first frames per block-free task and scene for the block-choice table; 0 skips it "
                         "(default: 20 with --states aimed, 0 with demos)")
    ap.add_argument("--shift", default="clean", help="--states aimed: render the states under a visual shift "
                    "(sim/shifts: NAME, NAME:1, or a .json path; default: clean); the report defaults to "
                    "results/segmentation_shifts/<shift>.md")
    ap.add_argument("--no-figure", action="store_true", help="skip the failure figures")
    ap.add_argument("--debug", action="store_true", help="a tiny run (4 states per scene, 2 first frames) in seconds")
    args = ap.parse_args(argv)
    from sim.shift_spec import load_shift

    try:
        shift = load_shift(args.shift)
    except ValueError as e:
        ap.error(f"--shift: {e}")
    if not shift.clean and args.states != "aimed":
        ap.error("--shift applies to --states aimed (a data set's recordings are never shifted)")
    if args.out is None:
        args.out = "results/segmentation.md" if args.states == "aimed" else "results/segmentation_demos.md"
        if not shift.clean:
            args.out = f"results/segmentation_shifts/{slug(shift.label)}.md"
    if args.first_steps is None:
        args.first_steps = 20 if args.states == "aimed" and shift.clean else 0
    if args.debug:
        args.n, args.first_steps = 4, 2
    try:
        segmenters = [from_spec(s) for s in args.segmenters.split(",") if s.strip()]
        if not segmenters:
            raise ValueError(f"no segmenters given; choose from: {', '.join(list_segmenters())}")
        scenes = [s for s in args.scenes.split(",") if s]
        if args.n < 1 or args.first_steps < 0:
            raise ValueError(f"--n must be >= 1 and --first-steps >= 0, got {args.n} and {args.first_steps}")
    except ValueError as e:
        ap.error(str(e))
    from segmenters.tools.renders import (FIRST_STEP_TASKS, load_demo_states, load_first_steps, load_renders,
                                          sim_fingerprint)

    t0 = time.time()
    if args.states == "demos":
        try:
            renders = load_demo_states(args.data, scenes, args.n, args.seed)
        except ValueError as e:
            ap.error(str(e))
    else:
        renders = load_renders(scenes, args.n, args.seed, shift=shift)
    first = load_first_steps(scenes, FIRST_STEP_TASKS, args.first_steps, args.seed) if args.first_steps else {}
    print(f"renders: {len(renders)} states, {sum(len(r) for r in first.values())} first frames "
          f"({time.time() - t0:.1f} s)", file=sys.stderr)
    # Records are comparable when their renders are identical: the digest is of the images themselves,
    # so a simulator change that does not change what the cameras see keeps earlier rows valid.
    digest = "+".join([renders.digest(), *(first[t].digest() for t in sorted(first))])
    render_info = {"scenes": scenes, "n_per_scene": args.n, "seed": args.seed, "first_steps": args.first_steps,
                   "renders_digest": hashlib.sha1(digest.encode()).hexdigest()[:12], "format": FORMAT}
    if args.states == "demos":  # (aimed records keep their old render_info, so they stay comparable)
        render_info.update(states="demos", data=args.data)
    if not shift.clean:
        render_info.update(shift=shift.identity())
    out = Path(args.out)
    data_dir = out.with_suffix("")  # results/segmentation.md -> results/segmentation/
    command = "python -m segmenters.tools.bench " + shlex.join(argv)
    for seg in segmenters:
        t1 = time.time()
        scores, ms, per_frame = evaluate(seg, renders)
        record: dict[str, Any] = {"label": seg.label(), "identity": seg.identity(),
                                  "privileged": seg.requirements.privileged, "render_set": render_info,
                                  "sim_fingerprint": sim_fingerprint(), "command": command, "scores": scores,
                                  "ms_per_image": ms}
        if first:
            record["block_choice"] = evaluate_block_choice(seg, first)
        name = slug(seg.label())
        if not args.no_figure and not seg.requirements.privileged:
            fig = data_dir / f"examples_{name}.png"
            if failure_figure(fig, seg.label(), renders, per_frame):
                record["figure"] = str(fig.relative_to(out.parent)) if fig.is_relative_to(out.parent) else str(fig)
        _write_text(data_dir / f"{name}.json", json.dumps(record, indent=1, default=float) + "\n")
        print(f"{seg.label()}: {time.time() - t1:.1f} s", file=sys.stderr)
    records, stale = [], []
    for path in sorted(data_dir.glob("*.json")):
        rec = json.loads(path.read_text())
        if rec.get("render_set") == render_info:
            records.append(rec)
        else:
            stale.append(path.name)
    records.sort(key=lambda r: (r["privileged"], r["label"]))  # one order whatever was run last: diffs stay small
    _write_text(out, render_report(records, render_info, stale))
    print(f"wrote {out} ({len(records)} segmenters) in {time.time() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
