"""python -m policy.tools.calvin_report: results/calvin.md, the project in CALVIN's own simulator.

    python -m policy.experiment report results/experiments/calvin.toml   # from the kept runs (the usual way)
    python -m policy.tools.calvin_report                       # from runs/calvin
    python -m policy.tools.calvin_report --runs runs/calvin --beside runs/eval,runs/shifts,runs/scaling/x1 \
--out results/calvin.md

Four parts: the scripted experts in calvin_env's four scenes (from ``sim.demos.expert_report --env
calvin``'s JSON), every segmenter's masks on calvin_env's A-C frames (``segmenters.tools.bench
--states demos --data data/calvin_env``'s JSON under results/calvin_segmenters/), the search
policy's three protocols in calvin_env's scene D (every ``policy.eval
--env calvin`` run folder under ``--runs``, on the shared subset: ``policy.tools.compare``, paired
tests between its segmenters), and beside them the look-alike's scene D on the same subset: for each
segmenter run in calvin_env, the look-alike run of that segmenter (ignoring its options: hsv in
calvin_env reads its own thresholds), search preset and seed under ``--beside``, its tasks protocol
counted on the tasks the calvin_env run started (runs/scaling/x1 holds the look-alike's oracle tasks run at 3 per
task; each beside run is named with its data build). Runs in two simulators are not paired (other
scenes, renderer, robot and demonstrations): the two sides stand beside each other with their
intervals, no test between them.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any

from policy.stats import wilson
from policy.tools.compare import chart, compare, load_run, paired_tests, pairs_table, parse_subset, table
from sim.defaults import CALVIN_DATA, DEFAULT_DATA

DEFAULT_SUBSET = "tasks=3,neutral=200,chains=100"  # issue 23's sizes: 3 per task, 200 neutral, 100 chains


def config(folder: Path) -> dict:
    """A run folder's config alone (its episodes are read where they are counted)."""
    return json.loads((Path(folder) / "config.json").read_text())


def run_folders(root: Path, env: str) -> list[Path]:
    """The search policy's run folders directly under ``root`` made in ``env`` (a config without
    ``env`` was made in the look-alike)."""
    if not root.is_dir():
        return []
    cfgs = {f: config(f) for f in sorted(root.iterdir()) if (f / "config.json").is_file()}
    return [f for f, c in cfgs.items() if c.get("env", "calvin-like") == env and c.get("policy", "search") == "search"]


def build_of(folder: Path) -> str | None:
    """The first 8 hex digits of the training manifest a run read (its config's data identity), if recorded."""
    m = ((config(folder).get("data_identity") or {}).get("training") or {}).get("manifest")
    return m[:8] if m else None


def no_demonstration_lines(folders: list[Path], summaries: list[dict]) -> list[str]:
    """For each run with subtasks failed for want of a demonstration (failure kind ``no demonstration``:
    no A-C window of the task with a block of the live block's size), how many of its subset's
    episodes and which tasks: a limit of the data set, counted as failures in the table above."""
    from collections import Counter

    from policy.base import FailureKind

    by_run = {s["run"]: s for s in summaries}
    out = []
    for f in folders:
        s = by_run.get(f.name)
        if s is None:
            continue
        _, rows = load_run(f)
        hit = Counter(r["tasks"][r["completed"]] for r in rows if r["id"] in s["_outcomes"]
                      and FailureKind.of_row(r) is FailureKind.NO_DEMONSTRATION)
        if hit:
            out.append(f"- `{s['run']}`: {sum(hit.values())} of {s['episodes']} episodes end at a subtask with no "
                       "demonstration to follow (" + ", ".join(f"{t} x{n}" for t, n in sorted(hit.items())) + ")")
    if not out:
        return []
    return ["Failed for want of a demonstration (counted as failures above): no A-C window of the task holds a "
            "block of the size the live block has in D, so the search has nothing to follow.", "", *out, ""]


def base(spec: str) -> str:
    return spec.split(":")[0]


def current_build(data: Path = Path(DEFAULT_DATA)) -> str | None:
    """The build of the look-alike's default data set here, or None when it has not been built."""
    from policy.run_config import data_build

    return data_build(data)


def beside_folders(calvin: list[Path], roots, subset: dict[str, int], prefer: str | None = None) -> list[Path]:
    """For each calvin_env run, a look-alike run in scene D, clean, of its segmenter (base name),
    protocol, search preset and seed with at least the subset's size, under any of ``roots`` (a
    folder or a list of them); when several, one on data build ``prefer`` (the default data set's
    build here) before one on an older build, then the largest."""
    from policy.tools.compare import subset_ids

    want = set()
    for f in calvin:
        cfg = config(f)
        want.add((base(cfg["segmenter"]), cfg["protocol"], cfg.get("search"), cfg.get("seed")))
    best: dict[tuple, tuple[int, Path]] = {}
    roots = [roots] if isinstance(roots, (str, Path)) else roots
    for f in (f for root in roots for f in run_folders(Path(root), "calvin-like")):
        cfg, rows = load_run(f)
        key = (base(cfg["segmenter"]), cfg["protocol"], cfg.get("search"), cfg.get("seed"))
        if key not in want or (cfg.get("scene") or "D") != "D" or (cfg.get("shift") or "clean") != "clean" \
                or cfg["protocol"] not in subset:
            continue
        try:
            subset_ids({**cfg, "tasks": None}, subset[cfg["protocol"]])
        except ValueError:  # smaller than the subset
            continue
        rank = (prefer is not None and build_of(f) == prefer, len(rows))
        if key not in best or rank > best[key][0]:
            best[key] = (rank, f)
    return [f for _, f in sorted(best.values(), key=lambda x: str(x[1]))]


def restrict_tasks(s: dict, tasks: list[str], per_task: int) -> dict:
    """A tasks summary counted on the episodes whose task is in ``tasks`` (the look-alike's 34 tasks
    against calvin_env's D, which cannot start one), ``per_task`` rollouts each."""
    kept = {i: o for i, o in s["_outcomes"].items() if o[2] in tasks}
    wins, planned = sum(o[0] for o in kept.values()), per_task * len(tasks)
    return {**s, "_outcomes": kept, "episodes": len(kept), "planned": planned, "complete": len(kept) == planned,
            "success_rate": wins / len(kept) if kept else None, "success_ci95": list(wilson(wins, len(kept))),
            "tasks": list(tasks)}


def experts_section(path: Path) -> str:
    if not path.is_file():
        return (f"No expert report at {path}: run `python -m sim.demos.expert_report --env calvin --attempts 10 "
                f"--workers 1`.\n")
    d = json.loads(path.read_text())
    scenes, goal = d["scenes"], d.get("goal_success", 0.9)
    lines = [f"From `{d.get('command', 'sim.demos.expert_report --env calvin')}` "
             "([calvin_experts.md](calvin_experts.md), "
             "every task and scene, with the failures' reasons). Judge: CALVIN's own task oracle.", "",
             "| scene | successes / attempts | tasks attempted | tasks under the goal (" + f"{100 * goal:.0f} %) |",
             "|---|---|---|---|"]
    for sc in scenes:
        cells = [(t, c[sc]) for t, c in d["cells"].items() if sc in c and c[sc]["attempts"]]
        wins, tries = sum(c["successes"] for _, c in cells), sum(c["attempts"] for _, c in cells)
        under = [f"{t} {c['successes']}/{c['attempts']}" for t, c in cells if c["successes"] < goal * c["attempts"]]
        lines.append(f"| {sc} | {wins}/{tries} ({100 * wins / max(tries, 1):.1f} %) | {len(cells)} | "
                     f"{', '.join(under) or 'none'} |")
    ends = d.get("dead_ends") or []
    if ends:
        lines += ["", "Recordings whose focus was never attempted, not counted above (no start state these experts "
                      "can do, e.g. a big block on the shelf, or a lead-in that left no free place; "
                      "calvin_experts.md's "
                      "notes): " + ", ".join(f"{e['task']} in {e['scene']} x{e['recordings']}" for e in ends) + "."]
    return "\n".join(lines) + "\n"


BLOCKS = ("red_block", "blue_block", "pink_block")


def segmenters_section(folder: Path, data_frames: int | None, ran: dict[str, list[str]] | None = None) -> list[str]:
    """Every segmenter's masks on calvin_env's A-C demonstration frames (``segmenters.tools.bench
    --states demos --data data/calvin_env``'s per-segmenter JSON under ``folder``): macro IoU over
    the blocks and over the other objects, per view, and one call's time; and, for the learned
    segmenters, which protocols they ran in D (``ran``: segmenter base name -> protocols) and what
    a run costs on this machine where they did not (a mask index over ``data_frames`` frames at
    their measured time per frame)."""
    files = sorted(folder.glob("*.json")) if folder.is_dir() else []
    recs = [r for r in (json.loads(f.read_text()) for f in files) if "A-C" in r.get("scores", {})]
    if not recs:
        return [f"No mask benchmark in calvin_env under {folder}: run `python -m segmenters.tools.bench --states demos "
                "--data data/calvin_env --scenes A,B,C --n 60 --seed 2 --segmenters "
                "hsv:params=segmenters/hsv_params_calvin.json,oracle,grounded,fastsam --out "
                f"{folder}.md`.", ""]

    def mean(view: dict, objs) -> str:
        v = [view[o]["iou"] for o in objs if o in view and view[o]["iou"] is not None]
        return f"{sum(v) / len(v):.2f}" if v else "-"

    lines = [f"From `{recs[0]['command']}` ([{folder.name}.md]({folder.name}.md), per object): masks on 60 "
             "demonstration frames of each of calvin_env's A, B and C (not D), re-rendered with calvin_env's ground "
             "truth. The learned segmenters were trained on the look-alike's renders only and have never seen "
             "calvin_env's. Mean IoU over objects, static / gripper view:", "",
             "| segmenter | blocks | button, switch, handles, LED, lightbulb | ms per call, static / gripper |",
             "|---|---|---|---|"]
    learned, split = [], []  # split: per learned segmenter, (blocks, other objects) IoU over both views
    for r in sorted(recs, key=lambda r: r["label"]):
        sc, ms = r["scores"]["A-C"], r.get("ms_per_image") or {}
        others = sorted({o for v in sc.values() for o in v} - set(BLOCKS))
        cells = [mean(sc[v], objs) for objs in (BLOCKS, others) for v in ("static", "gripper")]
        lines.append(f"| {r['label']} | {cells[0]} / {cells[1]} | {cells[2]} / {cells[3]} | "
                     f"{ms.get('static', float('nan')):.1f} / {ms.get('gripper', float('nan')):.1f} |")
        if not r.get("privileged") and not r["label"].startswith("hsv"):
            learned.append((r["label"], ms.get("static", 0.0) + ms.get("gripper", 0.0)))
            if "-" not in cells:
                split.append((min(map(float, cells[:2])), max(map(float, cells[2:]))))
    if not learned:
        return lines + [""]
    ran = ran or {}
    did = [(lab, ran[base(lab)]) for lab, _ in learned if base(lab) in ran and "[" not in lab]
    if split and all(b >= 0.7 and o < 0.5 for b, o in split):
        lines += ["", "The learned segmenters find calvin_env's blocks (IoU at least 0.7 in both views) but mostly "
                  "miss the objects of the block-free tasks (below 0.5)."]
    else:
        lines += ["", "The learned segmenters' masks here are in the table above."]
    if did:
        lines[-1] += " " + "; ".join(f"{lab} ran in D on {', '.join(ps)} (below)" for lab, ps in did) + "."
    rest = [(lab, t) for lab, t in learned if lab not in {d for d, _ in did}]
    if rest:
        cost = ", ".join(f"{lab} {t:.0f} ms" for lab, t in rest)
        lines[-1] += (" No run in D for " + ", ".join(lab for lab, _ in rest) + (" (nor for the protocols not named)"
                                                                                 if did else "") +
                      f": each control step segments both live views ({cost} as measured here, a shared machine, "
                      "against about 63 ms for calvin_env's own step with both cameras, results/sim_speed.md)")
        if data_frames:
            lines[-1] += (f", and the mask index covers the data set's {data_frames} training frames (about "
                          + ", ".join(f"{data_frames * t / 3.6e6:.1f} h" for _, t in rest) + " on one core)")
        lines[-1] += ("; they were left out for that cost on this 2-core machine, where the other issues' runs "
                      "share it.")
    return lines + [""]


def relabel(summaries: list[dict], suffix: str) -> list[dict]:
    """The chart's labels: the segmenter's name without its options (hsv's thresholds file), and the simulator."""
    return [{**s, "segmenter": f"{base(s['segmenter'])} ({suffix})"} for s in summaries]


def frames_of(data: Path) -> int | None:
    """How many frames the calvin_env data set's training split (A-C) holds, if built (None while a
    collector is still recording it: a partial count is no fact about the data set)."""
    from sim.demos.collect import is_complete

    if not (data / "training").is_dir() or is_complete(data) is False:
        return None
    n = sum(1 for _ in (data / "training").glob("episode_*.npz"))
    return n or None


DATA_RECORD = "data.json"  # beside the calvin_env runs: what the report reads of the data sets when they are not here


def _same_data_as_runs(runs: Path, data: Path) -> bool:
    """Whether the calvin_env data set at ``data`` is the one the kept runs under ``runs`` searched (their
    configs' training manifest); True when no run names one (older runs)."""
    from policy.run_config import data_identity

    named = set()
    for cfg_path in Path(runs).glob("*/config.json"):
        ident = (json.loads(cfg_path.read_text()).get("data_identity") or {}).get("training") or {}
        if ident.get("manifest"):
            named.add(ident["manifest"])
    if not named or not (data / "training").is_dir():
        return True
    return (data_identity(data, ("training",)).get("training") or {}).get("manifest") in named


def data_facts(runs: Path) -> tuple[int | None, str | None]:
    """(training frames of the calvin_env data set, the look-alike's data build) for the report: read off
    the data sets where they are here (and recorded in ``<runs>/data.json``), else off that record, so
    that the report of kept runs is the same on a machine without the data sets."""
    record = Path(runs) / DATA_RECORD
    kept = json.loads(record.read_text()) if record.is_file() else {}
    frames = (frames_of(Path(CALVIN_DATA)) if _same_data_as_runs(Path(runs), Path(CALVIN_DATA)) else None) \
        or kept.get("calvin_training_frames")
    build = current_build() or kept.get("look_alike_build")
    if frames and build and kept != {"calvin_training_frames": frames, "look_alike_build": build}:
        if Path(runs).is_dir():
            from sim.cache import atomic_write_text

            atomic_write_text(record, json.dumps({"calvin_training_frames": frames, "look_alike_build": build},
                                                 indent=1) + "\n")
    return frames, build


def report(runs: Path, beside, experts: Path, subset: dict[str, int], out: Path, cmd: str,
           segmenters: Path = Path("results/calvin_segmenters")) -> dict[str, Any]:
    from sim.cache import atomic_write_text

    calvin = run_folders(runs, "calvin")
    frames, build = data_facts(runs)
    beside = [beside] if isinstance(beside, (str, Path)) else list(beside)
    text = ["# The search policy in CALVIN's own simulator (calvin_env)", "",
            f"Made by `{cmd}`. CALVIN's simulator (calvin_env, MIT licence; sim/README.md \"CALVIN's own simulator\") "
            "runs CALVIN's four scenes and judges with CALVIN's task oracle; the demonstrations searched are our "
            "scripted experts' recordings in calvin_env's A, B and C (`python -m sim.demos.collect --env calvin`), "
            "not CALVIN's teleoperated data (517 GB, not available here), so no figure here is comparable with "
            "published CALVIN results (results/README.md \"Published CALVIN figures\").", "",
            "## Scripted experts in calvin_env's scenes A-D", "", experts_section(experts)]
    ran: dict[str, list[str]] = {}
    for f in calvin:
        cfg = config(f)
        ran.setdefault(base(cfg["segmenter"]), []).append(cfg["protocol"])
    text += ["## Segmenters' masks in calvin_env (scenes A-C)", "",
             *segmenters_section(segmenters, frames, ran)]
    result: dict[str, Any] = {"command": cmd, "subset": subset, "calvin": [], "beside": [], "pairs": []}
    text += ["## The search policy in calvin_env's scene D (zero-shot)", ""]
    if not calvin:
        text.append(f"No calvin_env run under {runs} yet: run `python -m policy.experiment run "
                    "results/experiments/calvin.toml` (oracle, then hsv with thresholds fitted on calvin_env's A-C "
                    "frames; resumable), then this command.\n")
    else:
        protos = {config(f)["protocol"] for f in calvin}
        sub = {p: k for p, k in subset.items() if p in protos}
        ours = compare(calvin, sub)
        result["calvin"] = ours
        pairs = paired_tests(ours)
        result["pairs"] = pairs
        seeds = sorted({s["seed"] for s in ours})
        parts = {"tasks": f"the first {sub.get('tasks')} rollouts of each task calvin_env's D can start",
                 "neutral": f"the first {sub.get('neutral')} neutral episodes",
                 "chains": f"the first {sub.get('chains')} chains"}
        text += [f"Each run on the same episodes: {', '.join(parts[p] for p in sub)}, seed "
                 f"{', '.join(map(str, seeds))}; 95 % intervals in brackets.", "",
                 table(ours, sub).rstrip(), ""]
        text += no_demonstration_lines(calvin, ours)
        if pairs:
            text += ["Paired tests between calvin_env's runs (b - a; exact McNemar, Holm over each protocol's "
                     "pairs):", "", pairs_table(pairs).rstrip(), ""]
        near = beside_folders(calvin, beside, sub, prefer=build)
        # one at a time: beside runs are not paired with each other, and may be on other data builds
        looks = [s for f in near for p in [config(f)["protocol"]] for s in compare([f], {p: sub[p]})]
        cal_tasks = next((s.get("tasks") for s in ours if s["protocol"] == "tasks" and s.get("tasks")), None)
        looks = [restrict_tasks(s, cal_tasks, sub['tasks']) if s["protocol"] == "tasks" and cal_tasks else s
                 for s in looks]
        builds = {f.name: build_of(f) for f in near}
        for s in looks:
            s["build"] = builds[s["run"]]
        result["beside"] = looks
        text += ["## Beside: the look-alike's scene D on the same subset", ""]
        if looks:
            text += [f"The look-alike runs of the same segmenters (search preset and seed as above; hsv with its own "
                     f"thresholds), counted on the same subset sizes{' and the same tasks' if cal_tasks else ''}: "
                     + ", ".join(f"`{s['run']}`" + (f" (data build {s['build']})" if s["build"] else "")
                                 for s in looks) + ". Another simulator: beside, not paired.", "",
                     table(looks, sub).rstrip(), ""]
            both = relabel(ours, "calvin_env") + relabel(looks, "look-alike")
            png = out.with_suffix(".png")
            chart(both, sub, png, title="single instructions, scene D of each simulator")
            text += [f"![calvin_env's D beside the look-alike's]({png.name})", ""]
        else:
            text.append(f"No look-alike run of these segmenters under {', '.join(map(str, beside))} "
                        "holds the subset (e.g. "
                        "python -m policy.experiment run results/experiments/segmenters_seed1.toml --only 'hsv-*').\n")
    body = "\n".join(text).rstrip() + "\n"
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, body)
    strip = lambda xs: [{k: v for k, v in x.items() if k != "_outcomes"} for x in xs]  # noqa: E731
    atomic_write_text(out.with_suffix(".json"), json.dumps({**result, "calvin": strip(result["calvin"]),
                                                            "beside": strip(result["beside"])}, indent=1))
    return result


def experiment_report(runs: list[tuple[str, Path]], out: Path, options: dict, made_by: str) -> list[Path]:
    """An experiment file's ``calvin`` report (policy.experiment): the report of the kept calvin_env runs
    ``runs`` (one folder) beside the look-alike's kept runs under ``options["beside"]`` (kept folders,
    ``results/runs/...``), written to ``out`` and its JSON. Returns the text files written."""
    folders = {Path(f).parent for _, f in runs}
    if len(folders) != 1:
        raise ValueError(f"{out}: a calvin report reads the runs of one folder, got {sorted(map(str, folders))}")
    beside = [Path(b) for b in options.get("beside", [])]
    subset = parse_subset(options["subset"]) if isinstance(options.get("subset"), str) else \
        dict(options.get("subset") or parse_subset(DEFAULT_SUBSET))
    report(folders.pop(), beside, Path(options.get("experts", "results/calvin_experts.json")), subset, Path(out),
           made_by)
    return [Path(out), Path(out).with_suffix(".json")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.calvin_report", description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", default="runs/calvin", help="the calvin_env run folders (default: %(default)s)")
    ap.add_argument("--beside", default="runs/eval,runs/shifts,runs/scaling/x1",
                    help="comma-separated folders of the look-alike's runs (default: %(default)s)")
    ap.add_argument("--experts", default="results/calvin_experts.json",
                    help="sim.demos.expert_report --env calvin's JSON (default: %(default)s)")
    ap.add_argument("--subset", default=DEFAULT_SUBSET, help="the shared subset per protocol (default: %(default)s)")
    ap.add_argument("--out", default="results/calvin.md", help="Markdown report (default: %(default)s)")
    args = ap.parse_args(argv)
    try:
        subset = parse_subset(args.subset)
        cmd = "python -m policy.tools.calvin_report " + shlex.join(argv if argv is not None else sys.argv[1:])
        beside = [Path(b.strip()) for b in args.beside.split(",") if b.strip()]
        report(Path(args.runs), beside, Path(args.experts), subset, Path(args.out), cmd.strip())
    except ValueError as e:
        ap.error(str(e))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
