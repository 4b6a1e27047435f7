"""python -m segmenters.tools.hsv_robust: choose a light-invariant hsv variant on A-C alone.

    python -m segmenters.tools.hsv_robust --write segmenters/hsv_params_robust.json

The shipped thresholds (``--base``) are kept as they are; what varies is the preprocessing in front
of them (``segmenters.hsv.Preprocess``): a median filter (aperture 0, 3 or 5) and a white balance
(``none``, ``gray_world``, ``brightness``) towards the mean R, G, B of the clean aimed renders of
the scenes (per view). Every combination is scored on the scenes (default A, B, C; D is refused) on
the three render sets of ``segmenters.tools.randomize_select``: ``aimed`` (clean, seed 0),
``demos`` (the scenes' demonstration frames, clean) and ``randomized`` (the aimed states under
``--val-randomize``, default ``all``, drawn with seed ``--val-seed``); the choice is the best mean
macro IoU over the three sets and both views (the simpler one on a tie, ``none`` / 0 first).
No shift file is read; with the default ``--val-randomize all`` the randomised set's ranges hold
evaluation-shift values (sim/shift_overlap.py), so that set is not unseen. Writes the chosen params
file (``--write``) and its section of ``--out`` (default results/randomization.md).
"""

from __future__ import annotations

import argparse
import itertools
import json
import shlex
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from segmenters.hsv import WHITE_BALANCES
from segmenters.tools.randomize_select import TITLE, score_table, set_scores, validation_sets
from sim.defaults import DEFAULT_DATA

MEDIANS = (0, 3, 5)
BEGIN, END = "<!-- segmenters.tools.hsv_robust: begin -->", "<!-- segmenters.tools.hsv_robust: end -->"


def reference_means(renders) -> dict[str, list[float]]:
    """Per view, the mean R, G, B of a render set (rounded to 0.1)."""
    return {v: [round(float(c), 1) for c in renders.rgb(v).reshape(-1, 3).mean(axis=0, dtype=np.float64)]
            for v in ("static", "gripper")}


def candidates() -> list[dict]:
    return [{"white_balance": wb, "median": m} for wb, m in itertools.product(WHITE_BALANCES, MEDIANS)]


def name(c: dict) -> str:
    return f"white_balance={c['white_balance']}, median={c['median']}"


def score(base_path: Path, pre: dict, sets: dict) -> dict:
    from segmenters.hsv import HSVSegmenter, Preprocess

    seg = HSVSegmenter(params=str(base_path))
    seg.params = replace(seg.params, preprocess=Preprocess.from_dict(pre, "candidate"))
    return set_scores(seg, sets)


def markdown(rows: list[dict], chosen: str, command: str, args, reference: dict) -> str:
    L = ["### hsv (light-invariant variant)", "",
         f"Made by `{command}`. The shipped thresholds with a preprocessing in front, scored on scenes "
         f"{args.scenes} ({args.n} states per scene and set); `randomized`: the aimed states under "
         f"`{args.val_randomize}` drawn with seed {args.val_seed}. Macro IoU (static / gripper). The white "
         f"balance's reference (mean R, G, B of the clean aimed renders): static {reference['static']}, "
         f"gripper {reference['gripper']}.", "",
         *score_table("preprocessing", [(r["name"], r["scores"]) for r in rows], chosen)]
    if chosen == name(candidates()[0]):
        L += ["", "No preprocessing beats the plain thresholds here, so no light-invariant variant is written: "
                  "what each one costs on some sets outweighs what it wins on the others."]
    return "\n".join(L) + "\n"


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m segmenters.tools.hsv_robust", description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", default="A,B,C", help="scenes to choose on (default A,B,C; D is refused)")
    ap.add_argument("--n", type=int, default=40, help="states per scene and set (default 40)")
    ap.add_argument("--base", default="segmenters/hsv_params.json", help="the thresholds kept (default: the shipped)")
    ap.add_argument("--val-randomize", default="all", help="the randomisation of the randomized set (default all)")
    ap.add_argument("--val-seed", type=int, default=101, help="its seed (default 101, as randomize_select's)")
    ap.add_argument("--data", default=DEFAULT_DATA, help="the data set of the demos set")
    ap.add_argument("--write", default="", help="write the chosen params file here")
    ap.add_argument("--out", default="results/randomization.md")
    return ap


def main(argv=None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    from sim.scene_spec import training_scenes

    try:
        names = training_scenes(args.scenes)
    except ValueError as e:
        ap.error(f"--scenes {args.scenes}: {e}")
    base = Path(args.base)
    if not base.is_file():
        ap.error(f"--base {args.base}: no such params file")
    if args.n < 1:
        ap.error(f"--n {args.n} must be at least 1")
    sets = validation_sets(names, args.n, args.data, args.val_randomize, args.val_seed)
    reference = reference_means(sets["aimed"])
    from tqdm import tqdm

    rows = []
    for c in tqdm(candidates(), desc="hsv preprocessing", unit="candidate"):
        pre = {**c, "reference": reference} if c["white_balance"] != "none" else c
        rows.append({"name": name(c), "preprocess": pre, "scores": score(base, pre, sets)})
    best = max(rows, key=lambda r: r["scores"]["mean"])  # max keeps the first of equal means: the simpler one
    command = "python -m segmenters.tools.hsv_robust " + shlex.join(argv if argv is not None else sys.argv[1:])
    from sim.cache import atomic_write_text, insert_between_markers

    if args.write and best["name"] == name(candidates()[0]):
        print(f"--write {args.write}: not written, the plain thresholds are chosen (no preprocessing)", file=sys.stderr)
    elif args.write:
        data = json.loads(base.read_text())
        data["preprocess"] = best["preprocess"]
        data.setdefault("provenance", {})
        data["provenance"] = {**data["provenance"], "preprocess": f"{command}: {best['name']} "
                              f"(mean IoU {best['scores']['mean']:.3f} on {','.join(names)})"}
        atomic_write_text(Path(args.write), json.dumps(data, indent=1) + "\n")
    out = Path(args.out)
    payload = {"command": command, "scenes": names, "reference": reference, "rows": rows, "chosen": best["name"]}
    atomic_write_text(out.with_name("randomization_hsv.json"), json.dumps(payload, indent=1) + "\n")
    insert_between_markers(out, markdown(rows, best["name"], command, args, reference), BEGIN, END,
                           title=TITLE)
    print(markdown(rows, best["name"], command, args, reference))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
