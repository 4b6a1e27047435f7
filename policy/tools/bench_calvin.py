"""python -m policy.tools.bench_calvin: where a calvin_env control step's time goes, with its own
renders and with sim.calvin_render's, side by side in one run.

Two calvin_env clients in one process, scene ``--scene`` (default D), take the same seeded random
relative actions, step by step in turn (so the machine's load falls on both alike), reset to one of
our symbolic states every 60 steps. One renders as calvin_env does (``fast_render=False``), the other
through sim.calvin_render (the default). Per step: physics (IK and 8 physics steps, calvin_env's
scene update), the static and the gripper render, the state observation, CALVIN's task oracle, and
hsv's masks of both views (the segmenter with calvin_env's thresholds, one object per step, as the
policy asks). Every frame's images of the two clients are compared: the renders must be equal.

Writes JSON and its section of results/performance.md (``--performance``), with the goal of
at least 30 control steps per second in one process with hsv met or not.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from sim.machine import Timers, describe

BEGIN, END = "<!-- policy.tools.bench_calvin: begin -->", "<!-- policy.tools.bench_calvin: end -->"
GOAL_STEPS_PER_S = 30.0
PARTS = ("physics", "render_static", "render_gripper", "state_obs", "task_oracle", "hsv_masks")
HSV = "hsv:params=segmenters/hsv_params_calvin.json"


def _actions(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1, 1, size=(n, 7))
    a[:, 3:6] *= 0.2  # mostly translations, like manipulation
    a[:, 6] = np.where(a[:, 6] >= 0, 1.0, -1.0)
    return a


def measure(steps: int, seed: int, scene: str = "D") -> dict:
    from segmenters.base import Query
    from segmenters.registry import from_spec
    from sim.calvin import CalvinEnv
    from sim.tasks import ANY_BLOCK, TASKS, primary_object, task_objects

    envs = {"calvin_env": CalvinEnv(scene, action_mode="relative", fast_render=False),
            "calvin_render": CalvinEnv(scene, action_mode="relative")}
    hsv = from_spec(HSV)
    clocks = {}
    for name, env in envs.items():
        c = clocks[name] = Timers()
        for cam in env.env.cameras:
            c.wrap(cam, "render", f"render_{cam.name}")
        c.wrap(env.env, "get_state_obs", "state_obs")
        c.wrap(env.tasks, "get_task_info", "task_oracle")
    acts = _actions(steps, seed)
    totals = defaultdict(float)
    equal = 0
    try:
        for i in range(steps):
            obs = {}
            for name, env in envs.items():
                t0 = time.perf_counter()
                if i % 60 == 0:
                    env.reset(seed=seed + i, options={"symbolic": int(i // 60) % 192})
                ob = env.step(acts[i])[0]
                mid = time.perf_counter()
                task = TASKS[i % len(TASKS)]
                query = Query(object=primary_object(task, "red_block" if task_objects(task)[0] == ANY_BLOCK else None))
                for view in ("static", "gripper"):
                    hsv.segment(ob[f"rgb_{view}"], view, query)
                end = time.perf_counter()
                totals[name] += end - t0
                clocks[name].seconds["hsv_masks"] += end - mid
                obs[name] = ob
            a, b = obs["calvin_env"], obs["calvin_render"]
            equal += all(np.array_equal(a[k], b[k]) for k in ("rgb_static", "rgb_gripper", "robot_obs", "scene_obs"))
        hidden = envs["calvin_render"].fast_render.stats["hidden_links"]
    finally:
        for env in envs.values():
            env.close()
    out = {}
    for name in envs:
        ms = {k: 1e3 * clocks[name].seconds[k] / steps for k in PARTS if k != "physics"}
        ms["physics"] = 1e3 * totals[name] / steps - sum(ms.values())
        out[name] = {"ms_per_step": {k: ms[k] for k in PARTS}, "steps_per_s": steps / totals[name]}
    return {"steps": steps, "equal_frames": equal, "hidden_links_per_step": hidden / steps, "modes": out}


def markdown(p: dict, json_path: Path) -> str:
    m = p["modes"]
    own, fast = m["calvin_env"], m["calvin_render"]
    L = ["## calvin_env's control step, with its renders and with sim.calvin_render's", "",
         f"Command: `{p['command']}` "
         f"(raw numbers: [{json_path.name}]({json_path.as_posix().removeprefix('results/')}))  ",
         f"Machine: {p['machine']}, load average at start {p['load_at_start']:.2f}{p.get('note') or ''}. "
         f"Scene {p['scene']}, {p['steps']} seeded random relative actions, two calvin_env clients in one process "
         "stepped in turn; a step here is env.step (physics, both cameras, state, CALVIN's task oracle) and hsv's "
         "masks of both views (calvin_env's thresholds). The policy's search and tracking are not in it "
         "(0.2 ms per step in our simulator's rollout section).", "",
         "| renders | " + " | ".join(PARTS) + " | total ms | control steps/s |", "|---|" + "---|" * (len(PARTS) + 2)]
    for label, r in (("calvin_env's own", own), ("sim.calvin_render (default)", fast)):
        ms = r["ms_per_step"]
        L.append(f"| {label} | " + " | ".join(f"{ms[k]:.2f}" for k in PARTS)
                 + f" | {sum(ms.values()):.2f} | **{r['steps_per_s']:.1f}** |")
    v = fast["steps_per_s"]
    L += ["", f"Frames whose images and states are equal between the two: {p['equal_frames']} of {p['steps']}. "
          f"Links hidden per step: {p['hidden_links_per_step']:.1f} (gripper camera). "
          f"Speed-up: {fast['steps_per_s'] / own['steps_per_s']:.2f}x.", "",
          f"Goal: at least {GOAL_STEPS_PER_S:.0f} control steps per second in one process with hsv: "
          f"{'met' if v >= GOAL_STEPS_PER_S else 'not met'} ({v:.1f}). "
          "The static camera's render is most of what is left; sim/calvin_render.py says why it is not cut "
          "further without changing pixels."]
    return "\n".join(L)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.bench_calvin", description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=300, help="control steps (default 300)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scene", default="D", help="calvin_env scene: A, B, C or D (default D)")
    ap.add_argument("--json", default="results/performance/calvin_step.json")
    ap.add_argument("--performance", default=None, help="also write the section of this file (results/performance.md)")
    ap.add_argument("--note", default="", help="what else ran, appended to the machine line")
    a = ap.parse_args(argv)
    if a.steps < 10:
        ap.error(f"--steps {a.steps} is too few; use at least 10")
    from sim.calvin import calvin_missing, check_scene

    why = calvin_missing()
    if why:
        ap.error(f"calvin_env is needed: {why}")
    try:
        check_scene(a.scene)
    except ValueError as e:
        ap.error(str(e))
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import shlex

    args = argv if argv is not None else sys.argv[1:]
    command = "python -m policy.tools.bench_calvin " + " ".join(map(shlex.quote, args))
    load0 = os.getloadavg()[0]
    payload = {"command": command.strip(), "machine": describe(), "load_at_start": load0, "scene": a.scene,
               "note": f"; {a.note}" if a.note else "", **measure(a.steps, a.seed, a.scene)}
    from sim.cache import atomic_write_text, insert_between_markers

    out = Path(a.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(payload, indent=2) + "\n")
    text = markdown(payload, out)
    print(text)
    if a.performance:
        insert_between_markers(a.performance, text, BEGIN, END)
    return 0


if __name__ == "__main__":
    sys.exit(main())
