"""python -m segmenters.tools.randomize_select: choose a learned segmenter's training recipe on A-C alone.

    python -m segmenters.tools.randomize_select --segmenter fastsam \\
        --candidates "demo_share=0;demo_share=0.5;demo_share=0.5,randomize=photometric;demo_share=0.5,randomize=all"
    python -m segmenters.tools.randomize_select --segmenter grounded \
--candidates "randomize=none;randomize=scene;randomize=all"

Each candidate recipe (``;``-separated; each a ``,``-separated list of the trainer's options:
``randomize`` = a sim/randomizations name, and for fastsam ``demo_share``) is trained on
``--train-scenes`` (default A,B) with the shipped weights' recipe otherwise (``--hours`` caps each
training), and scored on ``--val-scene`` (default C), a scene it never saw, on three render sets:

- ``aimed``: the benchmark's aimed states (clean, seed 0);
- ``demos``: the scene's own demonstration frames re-rendered (clean): the states the policy meets;
- ``randomized``: the aimed states under random shifts of the ``all`` randomisation drawn with
  another seed than any training render (``--val-randomize``): other light, woods, cameras, clutter.

Macro IoU per view and set (objects weighted equally). The choice: per candidate the mean over the
three sets and both views; the best mean is chosen. Scene D is refused. Each candidate's training
run (``--runs``/<segmenter>/<slug>) resumes, and its scores are kept in ``<out stem>/<segmenter>.json``
keyed by its weights' digest, so a rerun trains and scores only what is missing. Writes the
segmenter's section of ``--out`` (default results/randomization.md).

With ``--ship NAME`` the best recipe that randomises (the chosen one, unless no randomisation wins)
is then trained on every training scene (A, B, C) with the
shipped weights' recipe otherwise (``--trainer-args`` and ``--hours`` are the candidates' budget and
do not apply; ``--ship-args`` does) and shipped as ``segmenters/weights/<segmenter>_NAME.*``, which
``weights=NAME`` loads beside the default weights (``sim_rand`` for issue 25's randomised rows).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
from sim.defaults import DEFAULT_DATA

SEGMENTERS = ("fastsam", "grounded")
RECIPES = {  # the shipped weights' recipes (segmenters/weights/*.json), options a candidate may change
    "fastsam": ["--images", "480", "--val-images", "96", "--epochs", "30", "--imgsz", "224", "--seed", "2"],
    "grounded": ["--states", "400", "--val-states", "40", "--epochs", "30", "--lr", "3e-3", "--seed", "3"],
}
OPTIONS = {"fastsam": ("demo_share", "randomize"), "grounded": ("randomize",)}
SETS = ("aimed", "demos", "randomized")
TITLE = ("# Training recipes and variants of the segmenters, chosen on A-C\n\nEach section is written by the "
         "command it names (segmenters.tools.randomize_select, segmenters.tools.hsv_robust). Scene D is never used.\n")


def parse_candidates(kind: str, text: str) -> list[dict[str, str]]:
    out = []
    for part in filter(None, (p.strip() for p in text.split(";"))):
        opts = {}
        for kv in filter(None, (x.strip() for x in part.split(","))):
            k, eq, v = kv.partition("=")
            if not eq or k not in OPTIONS[kind]:
                raise ValueError(f"candidate {part!r}: bad option {kv!r}; {kind} takes {', '.join(OPTIONS[kind])}")
            opts[k] = v
        out.append(opts)
    if not out:
        raise ValueError(f"--candidates {text!r} names no candidate")
    return out


def slug(opts: dict[str, str]) -> str:
    return "_".join(f"{k}-{v}" for k, v in sorted(opts.items())) or "shipped"


def train(kind: str, opts: dict[str, str], scenes: str, hours: float, runs: Path, data: str,
          extra: list[str] = ()) -> Path:
    """Train (or resume) one candidate; returns its weights file."""
    out = runs / kind / slug(opts)
    cmd = [sys.executable, "-m", f"segmenters.tools.{kind}_train", "--out", str(out), "--scenes", scenes,
           *RECIPES[kind], "--hours", str(hours), *extra]
    for k, v in opts.items():
        cmd += [f"--{k.replace('_', '-')}", v]
    if kind == "fastsam":
        cmd += ["--data", data]
    weights = out / ("fastsam.pt" if kind == "fastsam" else "grounded.pt")
    report = out / "report.json"
    if not (weights.is_file() and report.is_file()):
        print("$ " + shlex.join(cmd), file=sys.stderr)
        subprocess.run(cmd, check=True)
    return weights


def validation_sets(scenes: list[str], n: int, data: str, val_randomize: str, seed: int) -> dict:
    """The three scoring sets of ``scenes``: aimed (clean, seed 0), demos (clean), randomized."""
    from segmenters.tools.renders import load_demo_states, load_renders

    return {"aimed": load_renders(scenes, n, 0), "demos": load_demo_states(data, scenes, n, 0),
            "randomized": load_renders(scenes, n, seed, randomize=val_randomize)}


def set_scores(seg, sets: dict) -> dict:
    """Per set and view the macro IoU over all of its renders, and their mean over sets and views."""
    from segmenters.tools.bench import evaluate

    out = {}
    for name, renders in sets.items():
        scores, _, _ = evaluate(seg, renders)
        scenes = sorted(set(renders.scene))
        group = scenes[0] if len(scenes) == 1 else "A-C"
        out[name] = {v: float(np.mean([s["iou"] for s in scores[group][v].values() if s["iou"] is not None]))
                     for v in scores[group]}
    out["mean"] = float(np.mean([out[s][v] for s in SETS for v in out[s]]))
    return out


def score_table(first: str, rows: list[tuple[str, dict]], chosen: str | None) -> list[str]:
    """The scores' table: a row per (name, scores), static / gripper per set, then the mean; the chosen one bold."""
    L = [f"| {first} | aimed | demos | randomized | mean |", "|---|---|---|---|---|"]
    for name, s in rows:
        cells = " | ".join(f"{s[x]['static']:.3f} / {s[x]['gripper']:.3f}" for x in SETS) + f" | {s['mean']:.3f}"
        L.append(f"| {f'**{name}** (chosen)' if name == chosen else name} | {cells} |")
    return L


def score(kind: str, weights: Path, scene: str, n: int, data: str, val_randomize: str, seed: int) -> dict:
    from segmenters.registry import from_spec

    return set_scores(from_spec(f"{kind}:weights={weights}"), validation_sets([scene], n, data, val_randomize, seed))


def training_note(kind: str, weights: Path) -> str | None:
    """How far a candidate trained, from its run's report: epochs, and the final training loss (grounded)
    or validation mask mAP50-95 (fastsam), so a table shows when a budget stopped a candidate early."""
    path = Path(weights).with_name("report.json")
    if not path.is_file():
        return None
    r = json.loads(path.read_text())
    if kind == "grounded":
        return f"{r['epochs_done']} epochs, final training loss {r['history'][-1]['loss']:.3f}"
    val = r.get("validation", {}).get("mask_mAP50-95")
    return f"{r['yolo']['epochs_done']} epochs" + (f", validation mask mAP50-95 {val:.3f}" if val is not None else "")


def markdown(kind: str, rows: list[dict], chosen: str | None, command: str, args) -> str:
    L = [f"### {kind}", "", f"Made by `{command}`. Trained on {args.train_scenes}, scored on scene {args.val_scene} "
         f"({args.n} states per set); `randomized`: the aimed states under `{args.val_randomize}` drawn with seed "
         f"{args.val_seed}. Macro IoU (static / gripper).", "",
         *score_table("recipe", [(r["recipe"], r["scores"]) for r in rows], chosen)]
    notes = [f"{r['recipe']}: {n}" for r in rows if (n := training_note(kind, r["weights"]))]
    if notes:
        L += ["", "Training: " + "; ".join(notes) + "."]
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m segmenters.tools.randomize_select",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--segmenter", required=True, help=f"one of: {', '.join(SEGMENTERS)}")
    ap.add_argument("--candidates", required=True, help="recipes, ';'-separated, e.g. 'randomize=none;randomize=all'")
    ap.add_argument("--train-scenes", default="A,B")
    ap.add_argument("--val-scene", default="C")
    ap.add_argument("--hours", type=float, default=0.25, help="training budget per candidate (default 0.25)")
    ap.add_argument("--n", type=int, default=40, help="states per scoring set (default 40)")
    ap.add_argument("--val-randomize", default="all", help="the randomisation of the randomized set (default all)")
    ap.add_argument("--val-seed", type=int, default=101,
                    help="its seed (training renders use 2 and 3, +1000 for validation)")
    ap.add_argument("--trainer-args", default="", help="more trainer options after the shipped recipe's (they win), "
                    "e.g. '--states 100 --epochs 5'")
    ap.add_argument("--data", default=DEFAULT_DATA)
    ap.add_argument("--runs", default="runs/randomize_select")
    ap.add_argument("--out", default="results/randomization.md")
    ap.add_argument("--ship", metavar="NAME", help="then train the best recipe that randomises on A, B, C "
                                                   "and ship it as weights=NAME (e.g. sim_rand)")
    ap.add_argument("--ship-args", default="", help="more trainer options for that training, e.g. '--threads 2'")
    args = ap.parse_args(argv)
    from sim.randomize import load_randomization
    from sim.scene_spec import training_scenes

    if args.segmenter not in SEGMENTERS:
        ap.error(f"--segmenter {args.segmenter!r}: choose one of {', '.join(SEGMENTERS)}")
    try:
        train_scenes = training_scenes(args.train_scenes)
        (val,) = training_scenes([args.val_scene])
        cands = parse_candidates(args.segmenter, args.candidates)
        load_randomization(args.val_randomize)
        for c in cands:
            load_randomization(c.get("randomize"))
    except ValueError as e:
        ap.error(str(e))
    if val in train_scenes:
        ap.error(f"--val-scene {val} is one of --train-scenes {','.join(train_scenes)}")
    if args.ship:
        from segmenters.shipped import shipped_path

        try:
            shipped_path(args.segmenter, args.ship)
        except ValueError as e:
            ap.error(f"--ship: {e}")
        if args.ship == "sim":
            ap.error("--ship sim would replace the default weights; name the new ones (e.g. sim_rand)")
    from sim.cache import atomic_write_text, file_digest, insert_between_markers

    out = Path(args.out)
    store = out.with_suffix("") / f"{args.segmenter}.json"
    kept = json.loads(store.read_text()) if store.is_file() else {}
    command = "python -m segmenters.tools.randomize_select " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    rows = []
    for c in cands:
        weights = train(args.segmenter, c, ",".join(train_scenes), args.hours, Path(args.runs), args.data,
                        shlex.split(args.trainer_args))
        key = json.dumps({"weights": file_digest(weights), "val": val, "n": args.n, "rand": args.val_randomize,
                          "seed": args.val_seed}, sort_keys=True)
        if key not in kept:
            kept[key] = {"recipe": slug(c), "options": c, "weights": str(weights),
                         "scores": score(args.segmenter, weights, val, args.n, args.data, args.val_randomize,
                                         args.val_seed)}
            store.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(store, json.dumps(kept, indent=1) + "\n")
        rows.append(kept[key])
    chosen = max(rows, key=lambda r: r["scores"]["mean"])["recipe"]
    md = markdown(args.segmenter, rows, chosen, command, args)

    def write(text: str) -> None:
        insert_between_markers(out, text, f"<!-- randomize_select {args.segmenter}: begin -->",
                               f"<!-- randomize_select {args.segmenter}: end -->", title=TITLE)

    line = None
    if args.ship:
        to_ship = ship_choice(rows)
        verdict = ("the chosen recipe" if slug(to_ship) == chosen else
                   f"the best that randomises; {chosen}, which does not, scored higher here")
        line = (f"`{args.segmenter}:weights={args.ship}`: {slug(to_ship)} ({verdict}), trained on A, B, C with "
                f"that candidate's settings and the trainer arguments of this command "
                f"(segmenters/weights/{args.segmenter}_{args.ship}.md has the full command; where they set the demo "
                f"share or the epochs, the weights differ from the default ones there too).\n")
    # "Shipped as" only once it is done: while the shipped recipe trains, the report says so
    write(md + (f"\nBeing shipped (training; rerun the command if it stops) as {line}" if line else ""))
    print(md)
    if line:
        ship(args.segmenter, to_ship, args)
        write(md + "\nShipped as " + line)
    return 0


def ship_choice(rows: list[dict]) -> dict[str, str]:
    """The recipe to ship: the best-scoring one that randomises (the point of a randomised row),
    else the best one; the report says whether it beat the unrandomised candidates."""
    randomised = [r for r in rows if r["options"].get("randomize", "none") not in ("", "none")]
    return max(randomised or rows, key=lambda r: r["scores"]["mean"])["options"]


def ship(kind: str, opts: dict[str, str], args) -> Path:
    """Train ``opts`` on every training scene with the shipped recipe (resumes) and ship it as ``args.ship``."""
    from segmenters.shipped import install
    from sim.scene_spec import TRAIN_SCENES

    weights = train(kind, opts, ",".join(TRAIN_SCENES), 0.0, Path(args.runs) / "ship", args.data,
                    shlex.split(args.ship_args))
    dest = install(kind, args.ship, weights)
    print(f"shipped {slug(opts)} trained on {','.join(TRAIN_SCENES)} as {dest} ({kind}:weights={args.ship})")
    return dest


if __name__ == "__main__":
    sys.exit(main())
