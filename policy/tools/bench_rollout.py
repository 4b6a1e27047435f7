"""python -m policy.tools.bench_rollout: control steps per second of the whole loop, per segmenter, \
and where the time goes.

One control step here is everything a policy.eval step does: the policy segments both live
views, scores them (tracking, and a search when it fires), picks an action; the simulator steps
the physics, renders both cameras and checks the tasks. The episodes are the tasks protocol's
first ``--episodes`` (round-robin over the tasks, live scene ``--scene``, default D, ``--search`` preset), each cut at
``--max-steps``, so every segmenter runs the same starts.

- one process: steps per second (wall and this process's CPU time), with a breakdown: physics,
  static render, gripper render, task check (the oracle's snapshot diff), segmentation, search +
  tracking, and the rest (policy bookkeeping, resets);
- all cores: the same episodes spread over ``--processes`` workers (sim.executor), total steps
  per second and per process, from the first episode's start to the last one's end (process
  start-up and index loading are not counted).

Writes a JSON file and its section of results/performance.md, with each goal met or not: hsv at
least 40 steps/s per core, fastsam and grounded at least 20 (where one falls short: how much of
a step its segmentation takes). ``--report-only`` writes the section again from the JSON,
measuring nothing.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from collections import defaultdict
from pathlib import Path

from sim.machine import Timers, describe
from sim.defaults import DEFAULT_DATA

BEGIN, END = "<!-- policy.tools.bench_rollout: begin -->", "<!-- policy.tools.bench_rollout: end -->"
GOAL_STEPS_PER_S = 40.0
# one process: segmenter -> (least steps/s, how the goal is worded)
GOALS = {"hsv": (GOAL_STEPS_PER_S, " per core"), "fastsam": (20.0, ""), "grounded": (20.0, "")}
PARTS = ("physics", "render_static", "render_gripper", "task_check", "segmentation", "search", "other")

_w: dict = {}


def _init(index_folder: str, spec: str, search: str, max_steps: int, profile: bool, scene: str = "D",
          search_scenes=None) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from policy.factory import make_env, make_policy
    from segmenters.registry import from_spec
    from sim import oracle

    segmenter = from_spec(spec)
    env = make_env(scene, segmenter)
    policy = make_policy("search", index=index_folder, segmenter=segmenter, search=search, scene=scene,
                         search_scenes=search_scenes)
    timers = Timers()
    if profile:
        timers.wrap(env.world, "step", "physics")
        timers.wrap(env.world, "render_static", "render_static")
        timers.wrap(env.world, "render_gripper", "render_gripper")
        timers.wrap(env.world, "snapshot", "task_check")
        timers.wrap(segmenter, "segment", "segmentation")
        timers.wrap(policy, "search", "search")
        timers.wrap(policy, "track", "search")
        timers.wrap(oracle, "completed_tasks", "task_check")  # sim.env calls it through the module
    _w.update(env=env, policy=policy, max_steps=max_steps, timers=timers)


def _episode(args) -> dict:
    from policy.protocols import run_episode

    ep, routes = args
    w = _w
    before = dict(w["timers"].seconds)
    start, t0, c0 = time.time(), time.perf_counter(), time.process_time()
    r = run_episode(w["env"], w["policy"], ep, routes, w["max_steps"])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    parts = {k: v - before.get(k, 0.0) for k, v in w["timers"].seconds.items()}
    return {"id": ep.id, "steps": int(sum(r.steps)), "wall": wall, "cpu": cpu, "parts": parts, "success": r.success,
            "start": start, "end": start + wall}


def measure(index_folder: str, spec: str, search: str, jobs: list, max_steps: int, processes: int,
            scene: str = "D", search_scenes=None) -> dict:
    from sim.executor import parallel_map

    init = (index_folder, spec, search, max_steps)
    _init(*init, True, scene, search_scenes)
    one = [_episode(j) for j in jobs]
    steps = sum(r["steps"] for r in one)
    wall, cpu = sum(r["wall"] for r in one), sum(r["cpu"] for r in one)
    parts = defaultdict(float)
    for r in one:
        for k, v in r["parts"].items():
            parts[k] += v
    parts["other"] = wall - sum(parts.values())
    out = {"segmenter": spec, "episodes": len(one), "steps": steps, "successes": sum(r["success"] for r in one),
           "one_process": {"wall_s": wall, "cpu_s": cpu, "steps_per_s": steps / wall, "steps_per_cpu_s": steps / cpu,
                           "ms_per_step": {k: 1e3 * parts.get(k, 0.0) / steps for k in PARTS}}}
    if processes > 1:
        rows = list(parallel_map(_episode, jobs, workers=processes, initializer=_init,
                                initargs=(*init, False, scene, search_scenes)))
        # from the first episode's start to the last one's end: worker start-up is not counted
        wall_all = max(r["end"] for r in rows) - min(r["start"] for r in rows)
        out["all_cores"] = {"processes": processes, "wall_s": wall_all, "steps_per_s": steps / wall_all,
                            "steps_per_s_per_process": steps / wall_all / processes,
                            "same_steps": (sorted((r["id"], r["steps"]) for r in rows)
                                           == sorted((r["id"], r["steps"]) for r in one))}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.bench_rollout", description=__doc__.split("\n\n")[0])
    ap.add_argument("--segmenters", default="hsv,oracle", help="comma-separated segmenter specs")
    ap.add_argument("--episodes", type=int, default=34, help="tasks-protocol episodes (one per task by default)")
    ap.add_argument("--max-steps", type=int, default=120)
    ap.add_argument("--search", default="ours")
    ap.add_argument("--processes", type=int, default=os.cpu_count() or 1,
                    help="for the all-cores figure (default: all)")
    ap.add_argument("--data", default=DEFAULT_DATA)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scene", default="D", help="live scene: a name or a .json path (default D)")
    ap.add_argument("--search-scenes",
                    help="comma-separated searched scenes (default: every training scene but the live one)")
    ap.add_argument("--tasks", help="comma-separated tasks to start from (default: every task); the mask index "
                    "then holds only theirs, so a slow segmenter's index builds in minutes")
    from policy.tools.bench_search import add_output_args, report_only, write_results

    add_output_args(ap, "results/performance/rollout.json")
    a = ap.parse_args(argv)
    if a.report_only:
        return report_only(ap, a, markdown, BEGIN, END)
    for name in ("episodes", "max_steps", "processes"):
        if getattr(a, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(a, name)}")
    from policy.config import parse_search
    from segmenters.registry import from_spec

    specs = [s.strip() for s in a.segmenters.split(",") if s.strip()]
    from policy.protocols import scene_name

    try:
        parse_search(a.search)
        for s in specs:
            from_spec(s)
        scene = scene_name(a.scene)
    except (ValueError, FileNotFoundError) as e:
        ap.error(str(e))
    search_scenes = sorted({x.strip() for x in a.search_scenes.split(",") if x.strip()}) if a.search_scenes else None
    command = " ".join(["python -m policy.tools.bench_rollout",
                        *(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))])
    from policy.runner import ensure_data, instructions
    from policy.index import build_index
    from policy.protocols import episodes, live_windows
    from policy.search_policy import searched_scenes
    from sim.tasks import TASKS

    data = Path(a.data)
    ensure_data(data, workers=min(2, os.cpu_count() or 1))
    have = {w.task for _, w in live_windows(data, scene)}
    tasks = tuple(t for t in TASKS if t in have)  # all 34 in the default data set
    only = None
    if a.tasks:
        only = [t.strip() for t in a.tasks.split(",") if t.strip()]
        bad = [t for t in only if t not in tasks]
        if bad:
            ap.error(f"--tasks: {', '.join(bad)} not among the tasks with demonstrations in scene {scene}: "
                     f"{', '.join(tasks)}")
        tasks = tuple(t for t in tasks if t in only)
    if not tasks:
        ap.error(f"the data set {data} has no demonstration in scene {scene} to start from")
    per_task = -(-a.episodes // len(tasks))
    eps = episodes("tasks", per_task, a.seed, data, instructions("test"), tasks, scene)
    # round-robin over tasks: the first rollout of every task, then the second, ...
    order = sorted(range(len(eps)), key=lambda i: (i % per_task, tasks.index(eps[i].tasks[0])))
    eps = [eps[i] for i in order][: a.episodes]
    jobs = [(e, {i: t for i, t in zip(e.instructions, e.tasks)}) for e in eps]  # true tasks: routing is not timed
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    results = []
    for spec in specs:
        from policy.index import with_block_variants

        index = build_index(data, spec, workers=min(2, os.cpu_count() or 1),
                            tasks=with_block_variants(tasks) if only else None)
        try:
            searched_scenes(index, scene, search_scenes)
        except ValueError as e:
            ap.error(str(e))
        print(f"{spec}: {len(jobs)} episodes, one process, then {a.processes} processes", file=sys.stderr)
        results.append(measure(str(index.folder), spec, a.search, jobs, a.max_steps, a.processes, scene,
                               search_scenes))
    payload = {"command": command, "machine": describe(),
               "load_at_start": load0, "search": a.search, "scene": scene, "max_steps": a.max_steps,
               "tasks": list(tasks) if only else None, "results": results}
    write_results(payload, Path(a.json), Path(a.md), markdown, BEGIN, END)
    return 0


def markdown(p: dict, json_path: Path) -> str:
    L = ["## Rollout throughput", "",
         f"Command: `{p['command']}` "
         f"(raw numbers: [{json_path.name}]({json_path.as_posix().removeprefix('results/')}))  ",
         f"Machine: {p['machine']}, load average at start {p['load_at_start']:.2f}. Search `{p['search']}`, "
         f"scene {p.get('scene', 'D')}, "
         f"tasks-protocol starts{' of ' + ', '.join(p['tasks']) if p.get('tasks') else ''}, at most {p['max_steps']} "
         "steps per episode. A step: both live views segmented, "
         "scored (and searched when the policy searches), physics, both renders, task check.", "",
         "| segmenter | episodes | steps | steps/s, one process (wall) | steps/s per CPU second | "
         "all cores: processes, total steps/s, per process |", "|---|---|---|---|---|---|"]
    for r in p["results"]:
        o, al = r["one_process"], r.get("all_cores")
        allc = (f"{al['processes']}, {al['steps_per_s']:.1f}, {al['steps_per_s_per_process']:.1f}" if al else "n/a")
        L.append(f"| {r['segmenter']} | {r['episodes']} | {r['steps']} | **{o['steps_per_s']:.1f}** | "
                 f"{o['steps_per_cpu_s']:.1f} | {allc} |")
    L += ["", "Where one step's time goes (ms per step, one process):", "",
          "| segmenter | " + " | ".join(PARTS) + " | total |", "|---|" + "---|" * (len(PARTS) + 1)]
    for r in p["results"]:
        ms = r["one_process"]["ms_per_step"]
        L.append(f"| {r['segmenter']} | " + " | ".join(f"{ms[k]:.2f}" for k in PARTS) + f" | {sum(ms.values()):.2f} |")
    goals = []
    for r in p["results"]:
        name = r["segmenter"].split(":")[0]
        if name not in GOALS or (name == "hsv" and r["segmenter"] != "hsv"):
            continue
        goal, per = GOALS[name]
        v, ms = r["one_process"]["steps_per_s"], r["one_process"]["ms_per_step"]
        line = (f"{r['segmenter']}, one process: {v:.1f} steps/s (goal: at least {goal:.0f}{per}): "
                f"{'met' if v >= goal else 'not met'}")
        if v < goal and name != "hsv":
            total = sum(ms.values())
            rest = total - ms["segmentation"]
            line += (f"; segmentation takes {ms['segmentation']:.1f} of its {total:.1f} ms per step, where the goal "
                     f"leaves it {1000.0 / goal - rest:.1f} ms beside the other parts' {rest:.1f}")
        goals.append(line + ".")
    for g in goals:
        L += ["", g]
    return "\n".join(L)


if __name__ == "__main__":
    sys.exit(main())
