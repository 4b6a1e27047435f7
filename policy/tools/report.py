"""python -m policy.tools.report: compare evaluation runs (summary.json files) in one table and charts.

    python -m policy.tools.report runs/eval/hsv-tasks-paper-seed0 runs/eval/oracle-tasks-paper-seed0 \
--out results/policy

Writes ``<out>/comparison.md`` (success rates with 95 % intervals, with the live scene and the
seed of each run; the paper's and CALVIN's published figures under a heading of their own, since
they are not comparable), ``<out>/summaries/<run>.json`` (each run's summary, copied), and
``<out>/per_task_<protocol>.png`` (success per task, one bar per run). A run is a policy.eval run
folder or a summary JSON file copied from one (``results/policy/summaries/<run>.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

from policy.summary import is_learned

# The paper's figures (CALVIN ABC -> D) and CALVIN's published long-horizon baselines.
PAPER = {"tasks": 0.614, "neutral": 0.572}
BASELINES = {  # rates of 1..5 tasks in a row, average length
    "HULC": ([0.418, 0.165, 0.057, 0.019, 0.011], 0.67),
    "RT-1": ([0.533, 0.222, 0.094, 0.038, 0.013], 0.90),
    "GR-1": ([0.854, 0.712, 0.596, 0.497, 0.401], 3.06),
}


BEGIN, END = "<!-- policy.tools.report: begin -->", "<!-- policy.tools.report: end -->"


def insert(path: Path, text: str, begin: str = BEGIN, end: str = END, title: str = "") -> None:
    """``sim.cache.insert_between_markers`` with this tool's markers by default."""
    from sim.cache import insert_between_markers

    insert_between_markers(path, text, begin, end, title)


def summary_path(run: Path) -> Path:
    """A run folder's summary.json, or the summary JSON file given itself."""
    run = Path(run)
    return run if run.suffix == ".json" else run / "summary.json"


def load(run: Path) -> dict:
    path = summary_path(run)
    if not path.is_file():
        raise FileNotFoundError(f"{run} has no summary.json (has the run finished? rerun policy.eval to write it)")
    s = json.loads(path.read_text())
    s["_run"] = Path(run).stem if Path(run).suffix == ".json" else Path(run).name
    return s


def label(s: dict) -> str:
    """A run's row name: its segmenter label; a learned policy's also names its weights (from the recorded
    command), since two candidates' runs share the label ``lcbc (ensemble)``."""
    name = s.get("segmenter_label", s["segmenter"])
    if not is_learned(s):
        return name
    import shlex

    words = shlex.split(s.get("command", ""))
    if "--weights" not in words[:-1]:
        return name
    w = Path(words[words.index("--weights") + 1])
    return f"{name}, weights {w.name if w.name != 'weights.pt' else '/'.join(w.parts[-3:-1])}"


def unique_names(runs: list[Path]) -> list[str]:
    """The file names of the runs' copied summaries: each folder's name, with its parents' names in front where
    two runs share one (two candidates' ``C-tasks``)."""
    names = [Path(r).stem if Path(r).suffix == ".json" else Path(r).name for r in runs]
    for depth in (2, 3):
        clash = {n for n in names if names.count(n) > 1}
        if not clash:
            break
        names = ["-".join(Path(r).resolve().parts[-depth:]) if n in clash else n for r, n in zip(runs, names)]
    return names


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _seed(s: dict) -> str:
    return f"{s['seed']} (development)" if s.get("seed") == 0 else str(s.get("seed", "-"))


def _search(s: dict) -> str:
    """The run's search by the values it recorded (``policy.config.search_label``)."""
    from policy.config import search_label

    return search_label(s.get("search"), s.get("search_config"))


NOT_COMPARABLE = ("These are other systems' figures on CALVIN itself. They are **not comparable** with ours: CALVIN "
                  "is another simulator (its own scenes, renderer and robot model), its demonstrations are "
                  "teleoperated play, not scripted experts, and its ABC split holds about 17.9 k annotated windows, "
                  "about 40 times our 421. They are printed for orientation only.")


def published(protocols) -> list[str]:
    """The paper's and CALVIN's published figures, under their own heading."""
    lines = ["", "### Published CALVIN figures (not comparable)", "", NOT_COMPARABLE, ""]
    shown = [p for p in ("tasks", "neutral") if p in protocols]
    if shown:
        lines += ["| protocol | the paper (CALVIN ABC->D) |", "|---|---|"]
        lines += [f"| {p} | {_pct(PAPER[p])} % |" for p in shown]
    if "chains" in protocols:
        lines += ["", "| method (CALVIN ABC->D, published) | 1 | 2 | 3 | 4 | 5 | avg len |",
                  "|---|---|---|---|---|---|---|"]
        for name, (rates, avg) in BASELINES.items():
            lines.append(f"| {name} | " + " | ".join(_pct(r) for r in rates) + f" | {avg:.2f} |")
    return lines


def table(summaries: list[dict]) -> str:
    lines = ["| protocol | scene | seed | segmenter | search | episodes | success % (95 % CI) | avg len (chains) | "
             "steps/s per worker | command |", "|---|---|---|---|---|---|---|---|---|---|"]
    for s in sorted(summaries, key=lambda s: (s["protocol"], s.get("scene", "D"), -s.get("seed", 0), s["segmenter"])):
        lo, hi = s["success_ci95"]
        avg = f"{s['avg_len']:.2f}" if "avg_len" in s else "-"
        sps = f"{s['steps_per_second']:.0f}" if s.get("steps_per_second") else "-"
        eps = str(s["episodes"]) if s.get("complete", True) else f"{s['episodes']} of {s['planned_episodes']} (partial)"
        lines.append(f"| {s['protocol']} | {s.get('scene', 'D')} | {_seed(s)} | {label(s)} "
                     f"| {_search(s)} | {eps} | {_pct(s['success_rate'])} ({_pct(lo)}-{_pct(hi)}) | {avg} | {sps} | "
                     f"`{s.get('command', '')}` |")
    chains = [s for s in summaries if "rates" in s]
    if chains:
        lines += ["", "Long-horizon chains (share of chains with at least k tasks done in a row):", "",
                  "| run | 1 | 2 | 3 | 4 | 5 | avg len |", "|---|---|---|---|---|---|---|"]
        for s in chains:
            lines.append(f"| {label(s)}, search {_search(s)}, scene {s.get('scene', 'D')}, "
                         f"seed {_seed(s)} ({s['episodes']} chains) | "
                         + " | ".join(_pct(r) for r in s["rates"]) + f" | {s['avg_len']:.2f} |")
    lines += published({s["protocol"] for s in summaries})
    return "\n".join(lines) + "\n"


def chart(summaries: list[dict], protocol: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    runs = [s for s in summaries if s["protocol"] == protocol]
    if not runs:
        return
    from sim.tasks import TASKS

    present = {t for s in runs for t in s["per_task"]}
    tasks = [t for t in TASKS if t in present]
    width = 0.8 / len(runs)
    fig, ax = plt.subplots(figsize=(14, 4.5))
    x = np.arange(len(tasks))
    for k, s in enumerate(runs):
        ax.bar(x + k * width - 0.4 + width / 2, [100 * s["per_task"].get(t, np.nan) for t in tasks], width,
               label=f"{label(s)}, search {_search(s)}, scene {s.get('scene', 'D')}, "
                     f"seed {s.get('seed', '-')}: {_pct(s['success_rate'])} %")
    ax.set_xticks(x, tasks, rotation=70, ha="right", fontsize=7)
    ax.set_ylabel("success %")
    ax.set_ylim(0, 100)
    ax.set_title(f"{protocol} protocol, per task", pad=8 + 12 * ((len(runs) + 2) // 3))
    # above the bars, not over them (the first tasks' bars reach the top)
    ax.legend(fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=min(3, len(runs)), frameon=False)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.report", description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run folders of python -m policy.eval, or their summary JSON files")
    ap.add_argument("--out", default="results/policy", help="output folder (default results/policy)")
    ap.add_argument("--readme", help="also put the table into this markdown file, between the lines "
                    f"{BEGIN!r} and {END!r} (added at the end when missing)")
    args = ap.parse_args(argv)
    try:
        summaries = [load(Path(r)) for r in args.runs]
    except FileNotFoundError as e:
        ap.error(str(e))
    for s, name in zip(summaries, unique_names([Path(r) for r in args.runs])):
        s["_run"] = name
    out = Path(args.out)
    (out / "summaries").mkdir(parents=True, exist_ok=True)
    for r, s in zip(args.runs, summaries):
        src, dst = summary_path(Path(r)), out / "summaries" / f"{s['_run']}.json"
        if not (dst.exists() and os.path.samefile(src, dst)):
            shutil.copyfile(src, dst)
        md = src.with_suffix(".md") if src.name != "summary.json" else src.parent / "summary.md"
        if md.is_file() and not ((out / "summaries" / f"{s['_run']}.md").exists()
                                 and os.path.samefile(md, out / "summaries" / f"{s['_run']}.md")):
            shutil.copyfile(md, out / "summaries" / f"{s['_run']}.md")
    from sim.cache import atomic_write_text

    cmd = "python -m policy.tools.report " + " ".join(argv if argv is not None else sys.argv[1:])
    title = "Evaluation runs" if any(map(is_learned, summaries)) else "Search policy runs"
    atomic_write_text(out / "comparison.md", f"# {title}\n\nCommand: `{cmd}`\n\n" + table(summaries))
    for protocol in sorted({s["protocol"] for s in summaries}):
        chart(summaries, protocol, out / f"per_task_{protocol}.png")
    if args.readme:
        insert(Path(args.readme), f"Made by `{cmd}`; charts: " + ", ".join(
            f"[{p}]({Path(os.path.relpath(out, Path(args.readme).parent)) / p})"
            for p in sorted(f"per_task_{x}.png" for x in {s["protocol"] for s in summaries}))
               + "\n\n" + table(summaries))
    print(f"wrote {out / 'comparison.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
