"""python -m policy.tools.scaling: how search and learning grow with the demonstrations (1x, 2x, 4x, 8x).

    python -m policy.tools.scaling --sizes 1,2,4 --build        # build the larger data sets (resumable)
    python -m policy.tools.scaling --sizes 1,2,4 --run          # every run that is missing, then the report
    python -m policy.tools.scaling --sizes 1,2,4 --report-only  # the report of what has run

Data sets: size k is ``sim.demos.collect --per-task 2k`` (the default is 2 recordings per task and
scene: 1x). Seed 0 throughout, so the recordings are nested (each unit's seed is its scene, task and
repetition: 2x holds 1x's recordings and as many new ones) and the validation split, scene D's
start states, is the same in every size: every size runs the same episodes. 1x is the default
data set; size k lives in ``data/calvin_like_x<k>``. A size is built with ``collect --reuse`` of the
largest complete smaller one, so only its new recordings are rendered (the frames equal a build
from scratch; tests/test_sim_collect.py).

Runs, in D on ``--seed`` (default 1): the tasks protocol (``--tasks-per`` rollouts per task) and
neutral (``--neutral`` episodes) for each segmenter and preset, and with ``--lcbc`` the learned
baseline retrained on each size with the shipped weights' recipe. Each is a policy.eval run folder
under ``--runs``/x<k>/ (resumes, refuses other settings).

Costs per size and segmenter: the mask index's size on disk and in memory, its build time (the
index's meta), and the wall time of each search in the runs of the first preset (p50, p95).

Writes ``--out`` (default results/scaling.md), its JSON and ``<out stem>.png`` (success against
annotated windows, log scale, 95 % intervals; cost against windows).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path
from sim.defaults import DEFAULT_DATA, STEP_LIMIT

PER_TASK_1X = 2


def data_folder(k: int, base: str = DEFAULT_DATA) -> Path:
    return Path(base) if k == 1 else Path(f"{base}_x{k}")


def build(k: int, base: str, workers: int, smaller: tuple[int, ...] = (), instructions: str | None = None) -> None:
    """Build size k; the largest complete size of ``smaller`` lends it its recordings (collect --reuse).
    ``instructions``: collect's train instruction set (default: its own, lang/data/train.json); a
    lender must have been made with the same set."""
    from sim.demos import collect

    out = data_folder(k, base)
    if collect.is_complete(out):
        return
    cmd = [sys.executable, "-m", "sim.demos.collect", "--out", str(out), "--per-task", str(PER_TASK_1X * k),
           "--workers", str(workers)]
    lender = next((data_folder(j, base) for j in sorted(smaller, reverse=True)
                   if j < k and collect.is_complete(data_folder(j, base))), None)
    if lender is not None:
        cmd += ["--reuse", str(lender)]
    if instructions:
        cmd += ["--instructions", str(instructions)]
    print("$ " + shlex.join(cmd), file=sys.stderr)
    subprocess.run(cmd, check=True)


def windows_of(data: Path) -> int:
    from sim.dataset import CalvinSplit

    return len(CalvinSplit(data / "training").windows)


def run_folder(runs: Path, k: int, who: str, protocol: str) -> Path:
    from policy.run_folder import slug as _slug

    return runs / f"x{k}" / f"{_slug(who)}-{protocol}"


def lcbc_weights(runs: Path, k: int) -> Path:
    return runs / f"x{k}" / "lcbc-train" / "weights.pt"


def jobs(args, sizes) -> list[tuple]:
    """(size, who, protocol, policy.eval_config.EvalConfig) of every run."""
    from policy.eval_config import EvalConfig

    out = []
    for k in sizes:
        common = dict(seed=args.seed, data=str(data_folder(k, args.base)), workers=args.workers,
                      max_steps=args.max_steps)
        for protocol, n in (("tasks", args.tasks_per), ("neutral", args.neutral)):
            if protocol not in args.protocols:
                continue
            tasks = args.tasks if args.tasks and protocol == "tasks" else None
            for seg in args.segmenters:
                for preset in args.presets:
                    who = f"{seg}-{preset}"
                    out.append((k, who, protocol, EvalConfig(segmenter=seg, search=preset, protocol=protocol,
                                                             episodes=n, tasks=tasks, **common,
                                                             out=str(run_folder(Path(args.runs), k, who, protocol)))))
            if args.lcbc:
                out.append((k, "lcbc", protocol, EvalConfig(policy="lcbc",
                                                            weights=str(lcbc_weights(Path(args.runs), k)),
                                                            protocol=protocol, episodes=n, tasks=tasks, **common,
                                                            out=str(run_folder(Path(args.runs), k, "lcbc", protocol)))))
    return out


def train_lcbc(k: int, args) -> None:
    """The learned baseline on size k with the shipped weights' recipe. Where size k's training split is
    the very build the shipped weights were trained on (their report names its manifest), those weights
    are that training's result and are copied instead of trained again."""
    w = lcbc_weights(Path(args.runs), k)
    if w.is_file():
        return
    from policy.lcbc.policy import DEFAULT_WEIGHTS, load_weights

    data = data_folder(k, args.base)
    if shipped_matches(data):
        import shutil

        from sim.cache import atomic_path

        w.parent.mkdir(parents=True, exist_ok=True)
        print(f"{data}: the shipped weights were trained on this build with this recipe: {DEFAULT_WEIGHTS} is used",
              file=sys.stderr)
        with atomic_path(w) as tmp:
            shutil.copyfile(DEFAULT_WEIGHTS, tmp)
        return
    cfg = load_weights(DEFAULT_WEIGHTS)["config"]
    spec = ",".join(f"{key}="
                    f"{'-'.join(map(str, v)) if isinstance(v, list) else str(v).lower() if isinstance(v, bool) else v}"
                    for key, v in cfg.items())
    cmd = [sys.executable, "-m", "policy.tools.train_lcbc", "--data", str(data), "--scenes",
           "A,B,C", "--config", spec, "--out", str(w.parent)]
    print("$ " + shlex.join(cmd), file=sys.stderr)
    subprocess.run(cmd, check=True)


def shipped_matches(data: Path) -> bool:
    """Whether the shipped weights' report names ``data``'s training build and the scenes A, B, C."""
    from policy.lcbc.policy import DEFAULT_WEIGHTS
    from policy.run_config import data_identity

    report = DEFAULT_WEIGHTS.with_suffix(".json")
    if not report.is_file() or not (data / "training").is_dir():
        return False
    r = json.loads(report.read_text())
    mine = data_identity(data, ("training",)).get("training")
    return bool(mine) and r.get("data") == mine and list(r.get("scenes") or []) == ["A", "B", "C"]


def costs(k: int, seg: str, args) -> dict:
    """Index size on disk and in memory, its build time, and the searches' wall time (first preset's runs)."""
    import numpy as np

    from policy.index import build_index
    from policy.validate import read_fold

    data = data_folder(k, args.base)
    ix = build_index(data, seg, workers=args.workers)
    disk = ix.disk_bytes()
    memory = sum(int(getattr(ix, a).nbytes) for a in ("static_bits", "static_area", "gripper_bits", "gripper_area"))
    ms = [t for protocol in ("tasks", "neutral")
          for r in read_fold(run_folder(Path(args.runs), k, f"{seg}-{args.presets[0]}", protocol))
          for t in r.get("search_ms", [])]
    return {"index_disk_mb": disk / 1e6, "masks_memory_mb": memory / 1e6, "rows": ix.rows,
            "build": ix.meta.get("build"), "index_windows": ix.meta.get("windows"), "searches": len(ms),
            "search_ms_p50": float(np.percentile(ms, 50)) if ms else None,
            "search_ms_p95": float(np.percentile(ms, 95)) if ms else None}


DATA_RECORD = "data.json"  # per size, beside its runs: the data set's build, windows and the measured costs


def data_record(args, k: int) -> Path:
    """Where size k's data record is kept: ``<runs>/x<k>/data.json`` (kept with the runs, so that a report
    of kept runs needs neither the data set nor its mask indexes)."""
    return Path(args.runs) / f"x{k}" / DATA_RECORD


def collect_results(args, sizes, report_only: bool = False) -> dict:
    """Per size: the runs' success, and the data set's build, windows and costs. The costs (index size, its
    build time, the searches' wall times) are measured where the data set is here, unless ``report_only``
    and a data record is kept: then the record is read (a report rebuilt from kept runs builds no index);
    a size measured here is recorded."""
    from policy.run_config import data_build
    from policy.stats import wilson
    from policy.validate import read_fold
    from sim.cache import atomic_write_text

    out: dict = {"sizes": {}}
    outcomes: dict[tuple[int, str, str], dict[int, bool]] = {}
    for k in sizes:
        data = data_folder(k, args.base)
        record = data_record(args, k)
        kept = json.loads(record.read_text()) if record.is_file() else None
        if report_only and kept is not None:
            entry = {"data": kept["data"], "build": kept["build"], "windows": kept["windows"], "runs": {}, "costs": {}}
        elif (data / "training").is_dir():
            kept = None
            entry = {"data": str(data), "build": data_build(data) or "", "windows": windows_of(data), "runs": {},
                     "costs": {}}
        else:
            continue
        for _, who, protocol, cfg in jobs(args, [k]):
            rows = read_fold(Path(cfg.out))
            n, s = len(rows), sum(bool(r["success"]) for r in rows)
            entry["runs"].setdefault(who, {})[protocol] = {"episodes": n, "successes": s, "rate": s / n if n else None,
                                                           "ci95": list(wilson(s, n))}
            outcomes[(k, who, protocol)] = {int(r["id"]): bool(r["success"]) for r in rows}
        for seg in args.segmenters:
            ran = any(r["episodes"] for preset in args.presets
                      for r in entry["runs"].get(f"{seg}-{preset}", {}).values())
            if not ran:  # its runs build its index: a report of what has run builds none
                entry["costs"][seg] = {"pending": f"no {seg} run of this size yet"}
                continue
            if kept is not None and seg in kept.get("costs", {}):
                entry["costs"][seg] = kept["costs"][seg]
                continue
            try:
                entry["costs"][seg] = costs(k, seg, args)
            except (ValueError, FileNotFoundError) as e:
                entry["costs"][seg] = {"error": str(e)}
        if kept is None and any("index_disk_mb" in c for c in entry["costs"].values()):
            record.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(record, json.dumps({x: entry[x] for x in ("data", "build", "windows", "costs")},
                                                 indent=1) + "\n")
        out["sizes"][str(k)] = entry
    planned = {"tasks": args.tasks_per * (len(args.tasks.split(",")) if args.tasks else n_tasks()),
               "neutral": args.neutral}
    out["gaps"] = preset_gaps(outcomes, [k for k in sizes if str(k) in out["sizes"]], args.segmenters, args.presets,
                              {p: planned[p] for p in args.protocols})
    return out


def n_tasks() -> int:
    """The tasks protocol's task count."""
    from sim.tasks import TASKS

    return len(TASKS)


def preset_gaps(outcomes: dict[tuple[int, str, str], dict[int, bool]], sizes: list[int], segmenters: list[str],
                presets: list[str], planned: dict[str, int]) -> list[dict]:
    """For each segmenter, protocol and preset after the first (the validated one), the gap to the first
    preset at every size on the same episodes (ids; every size runs the same scene-D episodes): the
    difference in success (first - other), its paired bootstrap 95 % interval and an exact McNemar p
    (Holm over the sizes); and the other preset's own change from the smallest to the largest size,
    paired too. ``verdict``, in plain words, is written only when every run is complete (``planned``
    episodes per protocol): "closes" when the gap's interval at the largest size reaches 0 or below,
    "narrows" when the gap is smaller there than at the smallest size but its interval is above 0,
    "does not close" otherwise; "no gap" when there was none to close at the smallest size."""
    from policy.stats import adjust, mcnemar, paired_bootstrap

    out = []
    ref = presets[0]
    for seg in segmenters:
        for other in presets[1:]:
            for protocol, n in planned.items():
                a_of = {k: outcomes.get((k, f"{seg}-{ref}", protocol), {}) for k in sizes}
                b_of = {k: outcomes.get((k, f"{seg}-{other}", protocol), {}) for k in sizes}
                rows = []
                for k in sizes:
                    m = mcnemar(a_of[k], b_of[k])  # both pair the dicts on their shared episode ids
                    if not m["n"]:
                        continue
                    bs = paired_bootstrap(a_of[k], b_of[k])
                    rows.append({"size": k, "paired": m["n"], "ref": (m["both"] + m["only_a"]) / m["n"],
                                 "other": (m["both"] + m["only_b"]) / m["n"], "gap": bs["diff"], "ci95": bs["ci95"],
                                 "p": m["p"]})
                for r, q in zip(rows, adjust([r["p"] for r in rows])):
                    r["p_holm"] = q
                g = {"segmenter": seg, "ref": ref, "other": other, "protocol": protocol, "sizes": rows}
                complete = len(rows) == len(sizes) >= 2 and all(
                    len(a_of[k]) == n and len(b_of[k]) == n for k in sizes)
                if complete:
                    first, last = rows[0], rows[-1]
                    own = mcnemar(b_of[first["size"]], b_of[last["size"]])
                    g["own_change"] = {"from": first["size"], "to": last["size"], "paired": own["n"],
                                       "diff": (own["only_b"] - own["only_a"]) / own["n"], "p": own["p"]}
                    if first["ci95"][0] <= 0:
                        g["verdict"] = "no gap"
                    elif last["ci95"][0] <= 0:
                        g["verdict"] = "closes"
                    elif last["gap"] < first["gap"]:
                        g["verdict"] = "narrows"
                    else:
                        g["verdict"] = "does not close"
                out.append(g)
    return out


def gap_words(g: dict) -> str:
    """One plain sentence of a ``preset_gaps`` entry."""
    pct = lambda x: f"{100 * x:.1f} %"  # noqa: E731
    pts = lambda x: f"{100 * x:+.1f}"  # noqa: E731
    rows = g["sizes"]
    head = f"**{g['segmenter']}, {g['protocol']}**: "
    span = ", ".join(f"{pts(r['gap'])} points at {r['size']}x [{100 * r['ci95'][0]:+.0f}, {100 * r['ci95'][1]:+.0f}]"
                     f" (n={r['paired']})" for r in rows)
    if "verdict" not in g:
        return head + "runs incomplete, no verdict yet" + (f"; gap so far (`{g['ref']}` - `{g['other']}`): {span}."
                                                           if rows else ".")
    first, last = rows[0], rows[-1]
    own = g["own_change"]
    change = (f"`{g['other']}` itself goes from {pct(first['other'])} at {own['from']}x to {pct(last['other'])} at "
              f"{own['to']}x on the same {own['paired']} episodes (McNemar p = {own['p']:.3g})")
    verdict = {
        "no gap": f"there is no gap to close: at {first['size']}x `{g['other']}` is not measurably below `{g['ref']}`",
        "closes": f"`{g['other']}` closes the gap with more data: at {last['size']}x its difference from `{g['ref']}` "
                  "is no longer measurable on these episodes "
                  f"(it could still be up to {100 * last['ci95'][1]:.0f} points)",
        "narrows": f"`{g['other']}` narrows the gap with more data but does not close it",
        "does not close": f"`{g['other']}` does not close the gap with more data",
    }[g["verdict"]]
    return (head + verdict + f". Gap (`{g['ref']}` - `{g['other']}`, paired 95 % interval): {span}; " + change + ".")


def published_lines(res: dict) -> list[str]:
    """The paper's own figures on CALVIN beside its preset's here at the largest size that ran it: for
    orientation only (another benchmark, teleoperated data, about 17.9 k windows), no test between them."""
    from policy.tools.report import PAPER

    sizes = [k for k in res["sizes"] if any(r.get("episodes") for w, runs in res["sizes"][k]["runs"].items()
                                            if w.endswith("-paper") for r in runs.values())]
    if not sizes:
        return []
    k = sizes[-1]
    e = res["sizes"][k]
    cells = []
    for w, runs in e["runs"].items():
        if not w.endswith("-paper"):
            continue
        for protocol in PAPER:
            r = runs.get(protocol)
            if r and r["episodes"]:
                lo, hi = r["ci95"]
                cells.append(f"{w.removesuffix('-paper')} {protocol} {100 * r['rate']:.1f} % "
                             f"[{100 * lo:.0f}, {100 * hi:.0f}]")
    return ["", f"For orientation only (not comparable: CALVIN is another simulator with teleoperated play data and "
                f"about 17.9 k annotated windows): the paper reports {100 * PAPER['tasks']:.1f} % (tasks) and "
                f"{100 * PAPER['neutral']:.1f} % (neutral) on CALVIN ABC->D; its preset here at {k}x "
                f"({e['windows']} windows): " + "; ".join(cells) + "."]


def markdown(res: dict, args, command: str) -> str:
    sizes = list(res["sizes"])
    who = list(dict.fromkeys(w for e in res["sizes"].values() for w in e["runs"]))
    L = ["# Scaling with data", "", f"Made by `{command}`. Scene D, seed {args.seed}; tasks {args.tasks_per} per task, "
         f"neutral {args.neutral}. Data set size k: `sim.demos.collect --per-task {PER_TASK_1X}k`, nested (1x's "
         "recordings are in 2x), the same scene-D start states in every size.", "",
         "| policy | protocol | " + " | ".join(f"{k}x ({res['sizes'][k]['windows']} windows"
                                              + (f", build {res['sizes'][k]['build']})" if res['sizes'][k].get('build')
                                                 else ")") for k in sizes) + " |",
         "|---|---|" + "---|" * len(sizes)]
    for w in who:
        for protocol in ("tasks", "neutral"):
            cells = []
            for k in sizes:
                r = res["sizes"][k]["runs"].get(w, {}).get(protocol)
                if not r or not r["episodes"]:
                    cells.append("-")
                else:
                    lo, hi = r["ci95"]
                    cells.append(f"{100 * r['rate']:.1f} [{100 * lo:.0f}, {100 * hi:.0f}] (n={r['episodes']})")
            L.append(f"| {w} | {protocol} | " + " | ".join(cells) + " |")
    if res.get("gaps"):
        L += ["", "## Does the paper's preset close the gap with more data?", "",
              "The gap is the validated preset's success minus the other's, on the same scene-D episodes at each "
              "size (every size runs the same start states), with a paired bootstrap 95 % interval; an interval "
              "that reaches 0 is a gap these episodes cannot measure, not proof of none.", ""]
        L += [f"- {gap_words(g)}" for g in res["gaps"]]
    L += published_lines(res)
    L += ["", "Costs. Search: the wall time of each search inside the runs of the first preset, which ran beside "
              "other runs (up to two processes per core), so they are not idle-machine figures; the search alone, on "
              "an idle machine and on replicated data up to 10x, is timed by `policy.tools.bench_search` "
              "(results/performance.md). Index: its size and build time.", "",
          "| segmenter | cost | " + " | ".join(f"{k}x" for k in sizes) + " |", "|---|---|" + "---|" * len(sizes)]
    for seg in args.segmenters:
        for key, label, fmt in (("search_ms_p50", "search p50 (ms)", "{:.3f}"),
                                ("search_ms_p95", "search p95 (ms)", "{:.3f}"),
                                ("index_disk_mb", "index on disk (MB)", "{:.0f}"),
                                ("masks_memory_mb", "masks in memory (MB)", "{:.0f}")):
            vals = [res["sizes"][k]["costs"].get(seg, {}).get(key) for k in sizes]
            L.append(f"| {seg} | {label} | " + " | ".join("-" if v is None else fmt.format(v) for v in vals) + " |")
        cells = [build_cell(c.get("build") or {}, c.get("index_windows"))
                 for c in (res["sizes"][k]["costs"].get(seg, {}) for k in sizes)]
        L.append(f"| {seg} | index build (s) | " + " | ".join(cells) + " |")
    L += ["", "Index build: the segmenting time of every chunk of windows summed (one process each), over every "
              "call of a resumed build; an index whose older chunks were not timed shows the wall time of the call "
              "that finished it and how many windows that call segmented."]
    return "\n".join(L) + "\n"


def build_cell(b: dict, windows: int | None) -> str:
    """An index build's time: its chunks' summed time when every chunk was timed, else the finishing
    call's wall time and the share of windows it segmented."""
    if b.get("chunk_seconds"):
        return f"{b['chunk_seconds']:.0f}"
    if not b.get("seconds") or not b.get("windows_built"):
        return "-"
    if windows and b["windows_built"] < windows:
        return f"{b['seconds']:.0f} for {b['windows_built']} of {windows} windows (resumed)"
    return f"{b['seconds']:.0f} ({b['workers']} worker{'s' if b['workers'] != 1 else ''})"


def chart(res: dict, args, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.cache import atomic_path

    sizes = list(res["sizes"])
    x = [res["sizes"][k]["windows"] for k in sizes]
    who = list(dict.fromkeys(w for e in res["sizes"].values() for w in e["runs"]))
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    from matplotlib.ticker import NullLocator

    def size_axis(ax) -> None:  # log scale, ticked at the sizes' window counts
        ax.set_xscale("log")
        ax.set_xticks(x, [f"{xi}\n({k}x)" for xi, k in zip(x, sizes)])
        ax.xaxis.set_minor_locator(NullLocator())
        ax.set_xlim(min(x) / 1.25, max(x) * 1.25)
        ax.set_xlabel("annotated windows (A-C)")
    for ax, protocol in zip(axes[:2], ("tasks", "neutral")):
        for w in who:
            pts = [(xi, res["sizes"][k]["runs"].get(w, {}).get(protocol)) for xi, k in zip(x, sizes)]
            pts = [(xi, r) for xi, r in pts if r and r["episodes"]]
            if not pts:
                continue
            xs = [p[0] for p in pts]
            ys = [100 * p[1]["rate"] for p in pts]
            err = [[100 * (p[1]["rate"] - p[1]["ci95"][0]) for p in pts],
                   [100 * (p[1]["ci95"][1] - p[1]["rate"]) for p in pts]]
            ax.errorbar(xs, ys, yerr=err, marker="o", capsize=3, label=w)
        size_axis(ax)
        ax.set_ylabel("success %")
        ax.set_title(f"{protocol} protocol, scene D")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    for seg in args.segmenters:
        ys = [res["sizes"][k]["costs"].get(seg, {}).get("search_ms_p50") for k in sizes]
        pts = [(xi, y) for xi, y in zip(x, ys) if y is not None]
        if pts:
            axes[2].plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=f"{seg}: search p50")
    size_axis(axes[2])
    axes[2].set_ylabel("ms per search")
    axes[2].set_title("cost of one search")
    axes[2].grid(alpha=0.3)
    if axes[2].get_legend_handles_labels()[0]:
        axes[2].legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def experiment_report(runs: list[tuple[str, Path]], out: Path, options: dict, made_by: str) -> list[Path]:
    """An experiment file's ``scaling`` report (policy.experiment): the report of the kept runs under
    ``<kept>/x<k>/`` (run name ``x<k>/<who>-<protocol>``) and their data records, written to ``out`` and
    its JSON. ``options``: this tool's settings by their long names (sizes, segmenters, presets, lcbc,
    tasks_per, neutral, seed, protocols). Returns the text files written."""
    roots = {Path(f).parent.parent for _, f in runs}
    if len(roots) != 1:
        raise ValueError(f"{out}: a scaling report reads the runs of one folder, got {sorted(map(str, roots))}")
    argv = []
    for key, value in options.items():
        if value is True:
            argv.append(f"--{key.replace('_', '-')}")
        elif value is not False:
            argv += [f"--{key.replace('_', '-')}", ",".join(map(str, value)) if isinstance(value, list) else str(value)]
    if main([*argv, "--runs", str(roots.pop()), "--out", str(out), "--report-only"], made_by=made_by) != 0:
        raise ValueError(f"{out}: the scaling report could not be written (see above)")
    return [Path(out), Path(out).with_suffix(".json")]


def main(argv=None, made_by: str | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.scaling", description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,2,4", help="data-set sizes in multiples of the default (default 1,2,4)")
    ap.add_argument("--segmenters", default="hsv,oracle")
    ap.add_argument("--presets", default="ours,paper",
                    help="search presets; the first one's runs give the search times")
    ap.add_argument("--lcbc", action="store_true", help="also the learned baseline, retrained on each size")
    ap.add_argument("--tasks-per", type=int, default=3)
    ap.add_argument("--neutral", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--protocols", default="tasks,neutral")
    ap.add_argument("--tasks", help="the tasks protocol on a comma-separated subset of tasks (a quick look)")
    ap.add_argument("--max-steps", type=int, default=STEP_LIMIT)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--base", default=DEFAULT_DATA, help="the 1x data set; size k is <base>_x<k>")
    ap.add_argument("--runs", default="runs/scaling")
    ap.add_argument("--out", default="results/scaling.md")
    ap.add_argument("--build", action="store_true", help="build the data sets that are missing (resumable)")
    ap.add_argument("--instructions", help="the train instruction set the larger sizes are built with (collect "
                                           "--instructions; it must be the one 1x was made with, which collect checks)")
    ap.add_argument("--run", action="store_true", help="run what is missing (after --build)")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--train-lcbc", action="store_true", help="train the learned baseline on each size (its "
                    "runs/.../x<k>/lcbc-train/weights.pt; resumable) and stop: what an experiment file's step runs")
    args = ap.parse_args(argv)
    try:
        sizes = sorted({int(x) for x in args.sizes.split(",") if x.strip()})
    except ValueError:
        ap.error(f"--sizes {args.sizes!r}: give whole numbers such as 1,2,4")
    if not sizes or sizes[0] < 1:
        ap.error(f"--sizes {args.sizes!r}: sizes are multiples >= 1 of the default data set")
    args.protocols = [s.strip() for s in args.protocols.split(",") if s.strip()]
    if not args.protocols or any(p not in ("tasks", "neutral") for p in args.protocols):
        ap.error(f"--protocols: choose from tasks, neutral, got {','.join(args.protocols)}")
    args.segmenters = [s.strip() for s in args.segmenters.split(",") if s.strip()]
    args.presets = [s.strip() for s in args.presets.split(",") if s.strip()]
    from policy.config import parse_search
    from segmenters.registry import from_spec

    try:
        for s in args.segmenters:
            from_spec(s)
        for p in args.presets:
            parse_search(p)
    except ValueError as e:
        ap.error(str(e))
    if args.train_lcbc:
        for k in sorted(sizes):
            train_lcbc(k, args)
        return 0
    if not (args.build or args.run or args.report_only):
        ap.error("give --build, --run, --train-lcbc or --report-only")
    if args.build or args.run:
        for k in sorted(sizes):
            build(k, args.base, args.workers, smaller=(1, *sizes), instructions=args.instructions)
    if args.run:
        from policy.eval_config import ConfigError
        from policy.runner import run_eval

        # the search runs first (minutes each), then the learned baseline's (an hour's training per size)
        for k, who, _, cfg in sorted(jobs(args, sizes), key=lambda j: j[1] == "lcbc"):
            if who == "lcbc":
                train_lcbc(k, args)
            try:
                run_eval(cfg)
            except ConfigError as e:
                ap.error(str(e))
    command = made_by or "python -m policy.tools.scaling " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    res = collect_results(args, sizes, report_only=args.report_only and not args.run)
    res.update(command=command, seed=args.seed, segmenters=args.segmenters, presets=args.presets)
    from sim.cache import atomic_write_text

    out = Path(args.out)
    atomic_write_text(out, markdown(res, args, command if made_by else
                                    command.replace(" --run", " --report-only").replace(" --build", "")))
    atomic_write_text(out.with_suffix(".json"), json.dumps(res, indent=1, default=str) + "\n")
    chart(res, args, out.with_suffix(".png"))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
