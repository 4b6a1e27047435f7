"""python -m policy.tools.run_speed: what whole evaluation runs cost, from their own summaries.

    python -m policy.tools.run_speed results/policy/summaries/hsv-chains-ours-seed0.json \\
        runs/eval/hsv-chains-ours-seed1 --performance results/performance.md

Each run (a policy.eval run folder or a summary JSON copied from one) gives its wall time (summed over
every resumption into its folder), episodes, control steps and workers; the table shows the hours a
run of 1000 episodes takes at that pace and each run's time against the first one's. A run's wall time
says how busy the machine was as much as how fast the code is: the text says what else ran beside
each run (``--note RUN=TEXT``). Writes its section of ``--performance`` (between its markers).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

BEGIN, END = "<!-- policy.tools.run_speed: begin -->", "<!-- policy.tools.run_speed: end -->"


def row(s: dict) -> dict:
    """The cost figures of one run's summary."""
    n, wall = int(s["episodes"]), float(s["wall_seconds"])
    steps = s.get("total_steps")
    if steps is None:
        raise ValueError(f"run {s.get('_run')}: its summary has no total_steps (rerun policy.eval to rewrite it)")
    return {"run": s["_run"], "protocol": s["protocol"], "segmenter": s.get("segmenter_label", s["segmenter"]),
            "seed": s["seed"], "episodes": n, "complete": bool(s.get("complete", True)), "steps": int(steps),
            "workers": int(s.get("workers", 1)), "wall_seconds": wall, "steps_per_second": steps / wall,
            "hours_per_1000": wall / n * 1000 / 3600}


def table(rows: list[dict], notes: dict[str, str]) -> str:
    base = rows[0]
    lines = ["| run | protocol | segmenter | seed | episodes | control steps | workers | wall | steps/s (all "
             "workers) | hours per 1000 episodes | time per step vs the first run | what else ran |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ratio = (r["wall_seconds"] / r["steps"]) / (base["wall_seconds"] / base["steps"])
        eps = f"{r['episodes']}" + ("" if r["complete"] else " (partial)")
        lines.append(f"| {r['run']} | {r['protocol']} | {r['segmenter']} | {r['seed']} | {eps} | {r['steps']} | "
                     f"{r['workers']} | {r['wall_seconds'] / 3600:.2f} h | {r['steps_per_second']:.1f} | "
                     f"{r['hours_per_1000']:.2f} | x{ratio:.2f} | {notes.get(r['run'], '-')} |")
    return "\n".join(lines)


def goal(r: dict, hours: float) -> str:
    h = r["hours_per_1000"]
    return (f"{r['run']}: {60 * h:.0f} minutes per 1000 episodes (goal: at most {60 * hours:.0f}): "
            f"{'met' if h <= hours else 'not met'}.")


def main(argv=None) -> int:
    from policy.tools.report import insert, load

    ap = argparse.ArgumentParser(prog="python -m policy.tools.run_speed", description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="policy.eval run folders or summary JSON files; the first is the reference")
    ap.add_argument("--note", action="append", default=[], metavar="RUN=TEXT",
                    help="what else ran on the machine beside RUN (its folder or file name)")
    ap.add_argument("--goal-hours", type=float, help="a goal for the last run: at most this many hours per 1000 "
                    "episodes (the text says whether it is met)")
    ap.add_argument("--performance", help="write the section into this markdown file (e.g. results/performance.md)")
    args = ap.parse_args(argv)
    notes = {}
    for n in args.note:
        name, sep, text = n.partition("=")
        if not sep or not text:
            ap.error(f"--note {n!r}: give RUN=TEXT")
        notes[name] = text
    try:
        rows = [row(load(Path(r))) for r in args.runs]
    except (FileNotFoundError, ValueError) as e:
        ap.error(str(e))
    unknown = sorted(set(notes) - {r["run"] for r in rows})
    if unknown:
        ap.error(f"--note names run(s) {', '.join(unknown)} not given; the runs: {', '.join(r['run'] for r in rows)}")
    if args.goal_hours is not None and args.goal_hours <= 0:
        ap.error(f"--goal-hours must be > 0, got {args.goal_hours}")
    cmd = "python -m policy.tools.run_speed " + shlex.join(argv if argv is not None else sys.argv[1:])
    text = "\n\n".join([
        "## Whole evaluation runs", f"Command: `{cmd}`. Wall time summed over every resumption of a run; "
        "time per step against the first run's (a ratio of two separate runs, so the machine's load at each "
        "time is part of it: see what else ran).", table(rows, notes)]
        + ([goal(rows[-1], args.goal_hours)] if args.goal_hours is not None else []))
    print(text)
    if args.performance:
        insert(Path(args.performance), text + "\n", BEGIN, END)
    return 0


if __name__ == "__main__":
    sys.exit(main())
