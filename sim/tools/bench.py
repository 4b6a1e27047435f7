"""python -m sim.tools.bench: control steps per second of the simulator, and what each part costs.

Measures, in scene D with seeded random relative actions: physics alone (one 30 Hz control
step = IK + 8 physics steps), each camera render alone, physics + both renders (the figure the
goal is about), and the whole Gymnasium step (renders + oracle snapshot). Also the direct
(non-composite) static render, for the ratio, and physics + both renders in N processes.
With calvin_env installed (sim.calvin; ``--calvin auto``, the default, measures it when it can be
imported), the same seeded actions in CALVIN's own scene D, in this run: its env.step (physics and
both cameras) and our wrapper's step (plus CALVIN's task oracle), so the two simulators' speeds are
a ratio measured side by side.
Writes a Markdown table (and JSON) so the output can be committed in results/.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from sim.machine import describe

CALVIN_ENV_STEPS_PER_S = 16.0  # CALVIN_FACTS.md's figure for this machine type, used when calvin_env is not installed
GOAL_STEPS_PER_S = 40.0


def _actions(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1, 1, size=(n, 7))
    a[:, 3:6] *= 0.2  # mostly translations, like manipulation
    return a


def _time(fn, n: int) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) per call."""
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - t0) / n, (time.process_time() - c0) / n


def measure(steps: int, seed: int, scene: str = "D") -> dict[str, tuple[float, float]]:
    """(wall, CPU) seconds per call of each part, in one process."""
    import gymnasium as gym

    import sim  # noqa: F401

    env = gym.make(f"CalvinLike-{scene}-v0").unwrapped
    env.reset(seed=seed)
    w = env.world
    acts = _actions(steps, seed)

    def reset_every(i, k=60):
        if i % k == 0:
            env.reset(seed=seed + i)

    out = {}
    out["physics"] = _time(lambda i: (reset_every(i), w.step(acts[i])), steps)
    out["render_static"] = _time(lambda i: w.render_static(), steps)
    out["render_static_direct"] = _time(lambda i: w.render_static(composite=False), max(steps // 4, 10))
    out["render_gripper"] = _time(lambda i: w.render_gripper(), steps)
    out["physics_and_renders"] = _time(lambda i: (reset_every(i), w.step(acts[i]), w.render_static(),
                                                  w.render_gripper()), steps)
    out["env_step"] = _time(lambda i: (reset_every(i), env.step(acts[i])), steps)
    env.close()
    return out


def measure_calvin(steps: int, seed: int, scene: str = "D") -> dict[str, tuple[float, float]]:
    """(wall, CPU) seconds per control step of calvin_env, rendering as it does: its own env.step, and
    sim.calvin's."""
    from sim.calvin import CalvinEnv

    # calvin_env's own renders (sim.calvin_render's faster ones: policy.tools.bench_calvin)
    env = CalvinEnv(scene, action_mode="relative", fast_render=False)
    acts = _actions(steps, seed)
    acts[:, 6] = np.where(acts[:, 6] >= 0, 1.0, -1.0)

    def reset_every(i, k=60):
        if i % k == 0:
            env.reset(seed=seed + i, options={"symbolic": int(i // k)})

    out = {"calvin_env_step": _time(lambda i: (reset_every(i), env.env.step(acts[i])), steps),
           "calvin_wrapper_step": _time(lambda i: (reset_every(i), env.step(acts[i])), steps)}
    env.close()
    return out


def _worker(args):
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    steps, seed = args
    return measure(steps, seed)["physics_and_renders"][0]


def parallel_steps_per_s(processes: int, steps: int, seed: int) -> float:
    """Total control steps per second (physics + both renders) of ``processes`` worlds at once."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    with ctx.Pool(processes) as pool:
        t0 = time.perf_counter()
        per_step = pool.map(_worker, [(steps, seed + k) for k in range(processes)])
        wall = time.perf_counter() - t0
    return float(sum(1.0 / s for s in per_step)), wall


def report(parts: dict[str, float], parallel: dict[int, float], command: str, calvin: dict | None = None) -> str:
    rows = [
        ("physics (IK + 8 physics steps)", "physics"),
        ("static render 200x200 (composite)", "render_static"),
        ("static render 200x200 (direct, for comparison)", "render_static_direct"),
        ("gripper render 84x84", "render_gripper"),
        ("**physics + both renders**", "physics_and_renders"),
        ("env.step (physics, renders, oracle snapshot)", "env_step"),
    ]
    lines = [
        "# Simulator speed",
        "",
        f"Command: `{command}`",
        "",
        f"Machine: {describe()}, "
        f"load average at start {os.getloadavg()[0]:.2f}. One process, scene D, seeded random relative actions, "
        "CPU renderer (ER_TINY_RENDERER).",
        "",
        "Wall time is what a user waits; CPU time is this process's own cost, which other load on a shared "
        "machine inflates less.",
        "",
        "| what | ms per call (wall) | ms per call (CPU) | calls per second (wall) | calls per second (CPU) |",
        "|---|---|---|---|---|",
    ]
    for label, key in rows:
        wall, cpu = parts[key]
        lines.append(f"| {label} | {wall * 1000:.2f} | {cpu * 1000:.2f} | {1.0 / wall:.1f} | {1.0 / cpu:.1f} |")
    for label, key in (("calvin_env: its env.step (physics, both cameras), scene D", "calvin_env_step"),
                       ("calvin_env through sim.calvin (plus CALVIN's task oracle)", "calvin_wrapper_step")):
        if calvin and key in calvin:
            wall, cpu = calvin[key]
            lines.append(f"| {label} | {wall * 1000:.2f} | {cpu * 1000:.2f} | {1.0 / wall:.1f} | {1.0 / cpu:.1f} |")
    sps = 1.0 / parts["physics_and_renders"][0]
    sps_cpu = 1.0 / parts["physics_and_renders"][1]
    ratio = parts["render_static_direct"][0] / parts["render_static"][0]
    if calvin:
        theirs = 1.0 / calvin["calvin_env_step"][0]
        versus = f"calvin_env's own step in this run: {theirs:.1f}, so {sps / theirs:.1f}x"
    else:
        versus = (f"calvin_env not installed here; CALVIN_FACTS.md gives about {CALVIN_ENV_STEPS_PER_S:.0f} on this "
                  f"machine type, so about {sps / CALVIN_ENV_STEPS_PER_S:.1f}x")
    lines += [
        "",
        f"Control steps per second with both cameras, one process: **{sps:.1f}** wall-clock "
        f"({sps_cpu:.1f} by CPU time) "
        f"(goal: at least {GOAL_STEPS_PER_S:.0f}; {versus}). The composite static render is {ratio:.1f}x faster than a "
        "direct render of the same image (both measured in this run).",
    ]
    if parallel:
        lines += ["", "| processes | total control steps per second (physics + both renders) |", "|---|---|"]
        for n, (total, _wall) in parallel.items():
            lines.append(f"| {n} | {total:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.tools.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300, help="control steps per measurement (default 300)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--processes", type=int, default=2, help="also measure this many processes at once (0: skip)")
    ap.add_argument("--out", default=None, help="write Markdown here (and JSON beside it)")
    ap.add_argument("--performance", default=None, help="also write the simulators' comparison as a section of "
                    "this file (e.g. results/performance.md)")
    ap.add_argument("--calvin", default="auto", choices=("auto", "yes", "no"),
                    help="also measure calvin_env (auto: when it can be imported)")
    args = ap.parse_args(argv)
    if args.steps < 10:
        ap.error(f"--steps {args.steps} is too few; use at least 10")
    if args.processes < 0:
        ap.error(f"--processes {args.processes} must be >= 0")
    command = "python -m sim.tools.bench " + " ".join(argv if argv is not None else sys.argv[1:])
    from sim.calvin import calvin_missing

    why = calvin_missing()
    if args.calvin == "yes" and why:
        ap.error(f"--calvin yes: {why}")
    parts = measure(args.steps, args.seed)
    calvin = measure_calvin(args.steps, args.seed) if args.calvin != "no" and why is None else None
    parallel = {n: parallel_steps_per_s(n, args.steps, args.seed) for n in sorted({1, args.processes})
                if args.processes}
    text = report(parts, parallel, command.strip(), calvin)
    print(text)
    if args.out:
        from sim.cache import atomic_write_text

        out = Path(args.out)
        atomic_write_text(out, text)
        atomic_write_text(out.with_suffix(".json"), json.dumps(
            {"seconds_per_call_wall_cpu": parts, "calvin_env": calvin,
             "parallel_steps_per_s": {str(k): v[0] for k, v in parallel.items()}, "command": command.strip()},
            indent=2) + "\n")
    if args.performance and calvin:
        from sim.cache import insert_between_markers

        ours, theirs = 1.0 / parts["env_step"][0], 1.0 / calvin["calvin_wrapper_step"][0]
        insert_between_markers(args.performance, "\n".join([
            "## The two simulators side by side", "",
            f"Command: `{command.strip()}` (the whole table: {args.out or 'its output'}). "
            "One process, scene D, the same "
            "seeded random relative actions, both cameras, in one run:", "",
            "| simulator | control steps per second (env.step, wall) |", "|---|---|",
            f"| ours (sim.env: physics, composite static render, gripper render, oracle snapshot) | {ours:.1f} |",
            "| calvin_env (its PlayTableSimEnv.step through sim.calvin, with CALVIN's task oracle) | "
            f"{theirs:.1f} |", "",
            f"Ours is {ours / theirs:.1f}x faster here."]),
            "<!-- sim.tools.bench: begin -->", "<!-- sim.tools.bench: end -->")
    return 0


if __name__ == "__main__":
    sys.exit(main())
