"""Summaries of a run's per-episode rows: success rates with 95 % intervals, per task, chain rates."""

from __future__ import annotations

from collections import defaultdict
from typing import Any, Iterable

from policy.stats import wilson


def is_learned(record: dict[str, Any]) -> bool:
    """Whether a run's config or summary is a learned policy's: its ``policy`` kind (policy.policies) says so;
    a kind not registered here (a run of a policy registered elsewhere) searches nothing either."""
    from policy.policies import get_policy_kind

    try:
        return get_policy_kind(record.get("policy", "search")).learned
    except ValueError:
        return True


def _task_order(tasks) -> list[str]:
    """The tasks in sim.tasks.TASKS order (unknown names last, sorted)."""
    from sim.tasks import TASKS

    return [t for t in TASKS if t in tasks] + sorted(t for t in tasks if t not in TASKS)


def summarize(rows: Iterable[dict[str, Any]], meta: dict[str, Any]) -> dict[str, Any]:
    rows = sorted(rows, key=lambda r: r["id"])
    n = len(rows)
    wins = sum(bool(r["success"]) for r in rows)
    attempts: dict[str, list[bool]] = defaultdict(list)  # every subtask attempted, by task
    for r in rows:
        for j, task in enumerate(r["tasks"][: r["completed"] + 1]):
            attempts[task].append(j < r["completed"])
    steps_ok = [s for r in rows for s in r["steps"][: r["completed"]]]
    total_steps = sum(sum(r["steps"]) for r in rows)
    episode_seconds = sum(r["seconds"] for r in rows)
    routed_ok = sum(t == g for r in rows for t, g in zip(r["tasks"], r["routed"]))
    routed_n = sum(len(r["routed"]) for r in rows)
    from policy.base import FailureKind

    failures: dict[str, int] = defaultdict(int)
    for r in rows:
        kind = FailureKind.of_row(r)
        if kind is not None:
            failures[kind.value] += 1
    out = {
        **meta,
        "episodes": n,
        "success_rate": wins / n if n else 0.0,
        "success_ci95": list(wilson(wins, n)),
        "per_task": {t: sum(attempts[t]) / len(attempts[t]) for t in _task_order(attempts)},
        "per_task_n": {t: len(attempts[t]) for t in _task_order(attempts)},
        "mean_steps_success": sum(steps_ok) / len(steps_ok) if steps_ok else None,
        "seconds_per_episode": episode_seconds / n if n else None,
        "steps_per_second": total_steps / episode_seconds if episode_seconds else None,
        "total_steps": total_steps,
        "routing_accuracy": routed_ok / routed_n if routed_n else None,
        "failures": dict(sorted(failures.items())),
        "searches_per_episode": sum(r["searches"] for r in rows) / n if n else None,
        "switches_per_episode": sum(r["switches"] for r in rows) / n if n else None,
    }
    subtasks = _subtasks(meta.get("protocol"), rows)
    if subtasks > 1:  # a chained protocol: the share of episodes with at least k subtasks done in a row
        rates = [sum(r["completed"] >= k for r in rows) / n if n else 0.0 for k in range(1, subtasks + 1)]
        out["rates"] = rates
        out["rates_ci95"] = [list(wilson(round(x * n), n)) for x in rates]
        out["avg_len"] = sum(rates)
    return out


def _subtasks(protocol: str | None, rows: list[dict[str, Any]]) -> int:
    """Subtasks per episode of ``protocol`` (policy.protocols' registry); a name it does not know (a run
    of a protocol registered elsewhere) is read off the rows."""
    from policy.protocols import get_protocol

    try:
        return get_protocol(protocol).subtasks
    except ValueError:
        return max((len(r["tasks"]) for r in rows), default=1)


def markdown(s: dict[str, Any]) -> str:
    lo, hi = s["success_ci95"]
    partial = ("" if s.get("complete", True)
               else f" (PARTIAL: {s['episodes']} of {s['planned_episodes']} episodes so far)")
    lines = [f"# {s['protocol']} protocol, segmenter {s['segmenter']}{partial}", "",
             f"Command: `{s.get('command', '')}`", "",
             f"- episodes: {s['episodes']} (seed {s['seed']}, search `{s['search']}`, max {s['max_steps']} steps "
             f"per subtask, scene {s.get('scene', 'D')}, shift {s.get('shift', 'clean')})",
             f"- success rate: **{100 * s['success_rate']:.1f} %** (95 % CI {100 * lo:.1f} to {100 * hi:.1f} %)"]
    if "rates" in s:
        lines.append("- tasks in a row: " + ", ".join(f"{k + 1}: {100 * r:.1f} %" for k, r in enumerate(s["rates"]))
                     + f"; average length **{s['avg_len']:.2f}**")
    if s["mean_steps_success"] is not None:
        lines.append(f"- mean steps of a successful subtask: {s['mean_steps_success']:.1f}")
    if s["routing_accuracy"] is not None:
        lines.append(f"- instructions routed to the right task: {100 * s['routing_accuracy']:.1f} %")
    if s["failures"]:
        lines.append("- failures: " + ", ".join(f"{k} {v}" for k, v in s["failures"].items()))
    if s.get("seconds_per_episode") is not None:
        lines.append(f"- {s['seconds_per_episode']:.1f} s per episode, {s['steps_per_second']:.1f} control steps/s "
                     f"per worker, wall {s.get('wall_seconds', 0):.0f} s with {s.get('workers')} worker(s)")
    lines += ["", "| task | success | attempts |", "|---|---|---|"]
    for t, r in s["per_task"].items():
        lines.append(f"| {t} | {100 * r:.0f} % | {s['per_task_n'][t]} |")
    return "\n".join(lines) + "\n"
