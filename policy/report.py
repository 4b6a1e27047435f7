"""python -m policy.report: compare evaluation runs (summary.json files) in one table and charts.

    python -m policy.report runs/eval/hsv-tasks-paper-seed0 runs/eval/oracle-tasks-paper-seed0 --out results/policy

Writes ``<out>/comparison.md`` (success rates with 95 % intervals beside the paper's and CALVIN's
published figures), ``<out>/summaries/<run>.json`` (each run's summary, copied), and
``<out>/per_task_<protocol>.png`` (success per task, one bar per run).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

# The paper's figures (CALVIN ABC -> D) and CALVIN's published long-horizon baselines.
PAPER = {"tasks": 0.614, "neutral": 0.572}
BASELINES = {  # rates of 1..5 tasks in a row, average length
    "HULC": ([0.418, 0.165, 0.057, 0.019, 0.011], 0.67),
    "RT-1": ([0.533, 0.222, 0.094, 0.038, 0.013], 0.90),
    "GR-1": ([0.854, 0.712, 0.596, 0.497, 0.401], 3.06),
}


BEGIN, END = "<!-- policy.report: begin -->", "<!-- policy.report: end -->"


def insert(path: Path, text: str, begin: str = BEGIN, end: str = END, title: str = "") -> None:
    """Replace what lies between the ``begin`` and ``end`` marker lines of ``path`` with ``text``
    (appended when the markers are missing; a new file starts with ``title``)."""
    from sim.cache import atomic_write_text

    old = path.read_text() if path.is_file() else (f"{title}\n" if title else "")
    BEGIN, END = begin, end
    block = f"{BEGIN}\n{text.rstrip()}\n{END}"
    if BEGIN in old and END in old:
        head, rest = old.split(BEGIN, 1)
        new = head + block + rest.split(END, 1)[1]
    else:
        new = (old.rstrip() + "\n\n" if old else "") + block + "\n"
    atomic_write_text(path, new)


def load(run: Path) -> dict:
    path = Path(run) / "summary.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run} has no summary.json (has the run finished? rerun policy.eval to write it)")
    s = json.loads(path.read_text())
    s["_run"] = Path(run).name
    return s


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def table(summaries: list[dict]) -> str:
    lines = ["| protocol | segmenter | search | episodes | success % (95 % CI) | paper on CALVIN | "
             "avg len (chains) | steps/s per worker | command |", "|---|---|---|---|---|---|---|---|---|"]
    for s in sorted(summaries, key=lambda s: (s["protocol"], s["segmenter"])):
        lo, hi = s["success_ci95"]
        paper = _pct(PAPER[s["protocol"]]) if s["protocol"] in PAPER else "-"
        avg = f"{s['avg_len']:.2f}" if "avg_len" in s else "-"
        sps = f"{s['steps_per_second']:.0f}" if s.get("steps_per_second") else "-"
        eps = str(s["episodes"]) if s.get("complete", True) else f"{s['episodes']} of {s['planned_episodes']} (partial)"
        lines.append(f"| {s['protocol']} | {s.get('segmenter_label', s['segmenter'])} | {s['search']} | {eps} | "
                     f"{_pct(s['success_rate'])} ({_pct(lo)}-{_pct(hi)}) | {paper} | {avg} | {sps} | "
                     f"`{s.get('command', '')}` |")
    chains = [s for s in summaries if "rates" in s]
    if chains:
        lines += ["", "Long-horizon chains (share of chains with at least k tasks done in a row):", "",
                  "| method | 1 | 2 | 3 | 4 | 5 | avg len |", "|---|---|---|---|---|---|---|"]
        for s in chains:
            lines.append(f"| ours, {s.get('segmenter_label', s['segmenter'])} ({s['episodes']} chains) | "
                         + " | ".join(_pct(r) for r in s["rates"]) + f" | {s['avg_len']:.2f} |")
        for name, (rates, avg) in BASELINES.items():
            lines.append(f"| {name} (CALVIN ABC->D, published) | " + " | ".join(_pct(r) for r in rates) + f" | {avg:.2f} |")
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
               label=f"{s.get('segmenter_label', s['segmenter'])}, search {s['search']}: {_pct(s['success_rate'])} %")
    if protocol in PAPER:
        ax.axhline(100 * PAPER[protocol], color="k", ls="--", lw=0.8, label=f"paper (CALVIN): {_pct(PAPER[protocol])} %")
    ax.set_xticks(x, tasks, rotation=70, ha="right", fontsize=7)
    ax.set_ylabel("success %")
    ax.set_ylim(0, 100)
    ax.set_title(f"{protocol} protocol in scene D (zero-shot), per task")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.report", description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run folders of python -m policy.eval")
    ap.add_argument("--out", default="results/policy", help="output folder (default results/policy)")
    ap.add_argument("--readme", help="also put the table into this markdown file, between the lines "
                    f"{BEGIN!r} and {END!r} (added at the end when missing)")
    args = ap.parse_args(argv)
    try:
        summaries = [load(Path(r)) for r in args.runs]
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    (out / "summaries").mkdir(parents=True, exist_ok=True)
    for r, s in zip(args.runs, summaries):
        shutil.copyfile(Path(r) / "summary.json", out / "summaries" / f"{s['_run']}.json")
        if (Path(r) / "summary.md").is_file():
            shutil.copyfile(Path(r) / "summary.md", out / "summaries" / f"{s['_run']}.md")
    from sim.cache import atomic_write_text

    cmd = "python -m policy.report " + " ".join(argv if argv is not None else sys.argv[1:])
    atomic_write_text(out / "comparison.md", f"# Search policy in scene D\n\nCommand: `{cmd}`\n\n" + table(summaries))
    for protocol in sorted({s["protocol"] for s in summaries}):
        chart(summaries, protocol, out / f"per_task_{protocol}.png")
    if args.readme:
        insert(Path(args.readme), f"Made by `{cmd}`; charts: " + ", ".join(
            f"[{p}]({Path(os.path.relpath(out, Path(args.readme).parent)) / p})" for p in sorted(f"per_task_{x}.png" for x in {s["protocol"] for s in summaries}))
               + "\n\n" + table(summaries))
    print(f"wrote {out / 'comparison.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
