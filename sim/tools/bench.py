"""python -m sim.tools.bench: control steps per second of the simulator, and what each part costs.

Measures, in scene D with seeded random relative actions: physics alone (one 30 Hz control
step = IK + 8 physics steps), each camera render alone, physics + both renders (the figure the
goal is about), and the whole Gymnasium step (renders + oracle snapshot). Also the direct
(non-composite) static render, for the ratio, and physics + both renders in N processes.
Writes a Markdown table (and JSON) so the output can be committed in results/.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

CALVIN_ENV_STEPS_PER_S = 16.0  # measured on this machine type (CALVIN_FACTS.md)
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
    out["physics_and_renders"] = _time(lambda i: (reset_every(i), w.step(acts[i]), w.render_static(), w.render_gripper()), steps)
    out["env_step"] = _time(lambda i: (reset_every(i), env.step(acts[i])), steps)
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


def report(parts: dict[str, float], parallel: dict[int, float], command: str) -> str:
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
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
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
    sps = 1.0 / parts["physics_and_renders"][0]
    sps_cpu = 1.0 / parts["physics_and_renders"][1]
    ratio = parts["render_static_direct"][0] / parts["render_static"][0]
    lines += [
        "",
        f"Control steps per second with both cameras, one process: **{sps:.1f}** wall-clock ({sps_cpu:.1f} by CPU time) "
        f"(goal: at least {GOAL_STEPS_PER_S:.0f}; calvin_env here: about {CALVIN_ENV_STEPS_PER_S:.0f}, "
        f"so {sps / CALVIN_ENV_STEPS_PER_S:.1f}x). The composite static render is {ratio:.1f}x faster than a direct render "
        "of the same image (both measured in this run).",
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
    args = ap.parse_args(argv)
    if args.steps < 10:
        ap.error(f"--steps {args.steps} is too few; use at least 10")
    if args.processes < 0:
        ap.error(f"--processes {args.processes} must be >= 0")
    command = "python -m sim.tools.bench " + " ".join(argv if argv is not None else sys.argv[1:])
    parts = measure(args.steps, args.seed)
    parallel = {n: parallel_steps_per_s(n, args.steps, args.seed) for n in sorted({1, args.processes}) if args.processes}
    text = report(parts, parallel, command.strip())
    print(text)
    if args.out:
        from sim.cache import atomic_write_text

        out = Path(args.out)
        atomic_write_text(out, text)
        atomic_write_text(out.with_suffix(".json"), json.dumps(
            {"seconds_per_call_wall_cpu": parts, "parallel_steps_per_s": {str(k): v[0] for k, v in parallel.items()},
             "command": command.strip()}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
