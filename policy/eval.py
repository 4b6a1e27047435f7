"""python -m policy.eval: evaluate a policy (default: the search policy) on one protocol in a live scene (default D).

    python -m policy.eval --segmenter hsv                       # protocol tasks, 34 x 10 rollouts
    python -m policy.eval --segmenter hsv --scene A --search-scenes B,C   # a held-out training scene
    python -m policy.eval --segmenter hsv --protocol chains --episodes 100 --workers 2
    python -m policy.eval --segmenter hsv --protocol chains --executor ray --address auto --workers 64
    python -m policy.eval --policy lcbc --protocol neutral      # the learned baseline (shipped weights)

The command line is ``policy.eval_config.EvalConfig`` (each flag a field of it) and the run is
``policy.runner.run_eval``; experiment files (``python -m policy.experiment``) build the same configs.
A run folder (``--out``, default runs/eval/<segmenter>-<protocol>-<search>-seed<seed>) receives
config.json, episodes.jsonl (one line per finished episode, appended as episodes end), and at the
end summary.json and summary.md (``policy.run_folder``). A rerun with the same settings continues:
finished episodes are kept, a half-written last line is dropped, nothing is duplicated. Finished
episodes whose instructions the router now routes otherwise (it was refitted since) are run again;
their old rows move to episodes.rerouted.jsonl. When the default data set (``data/calvin_like``) does
not exist, it is built first (``python -m sim.demos.collect``); any other ``--data`` must exist (or
pass ``--build-data`` to build the default preset there).

The live scene (``--scene``: a name or a .json path, through sim's scene loader) and the searched
scenes (``--search-scenes``, default every training scene of the data set but the live one) are
options; the live scene's own windows are never searched unless ``--search-live-scene`` says so.
"""

from __future__ import annotations

import argparse
import sys

from sim.defaults import CALVIN_DATA, DEFAULT_DATA, STEP_LIMIT, TEST_SCENE


def parser() -> argparse.ArgumentParser:
    from policy.eval_config import DEFAULT_WORKERS, INSTRUCTION_SETS, ROUTINGS
    from policy.policies import list_policies
    from policy.protocols import get_protocol, list_protocols

    sizes = ", ".join(f"{p} {get_protocol(p).default_episodes}" for p in list_protocols())
    ap = argparse.ArgumentParser(prog="python -m policy.eval", description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default="search", help=f"one of: {', '.join(list_policies())} (default: search, "
                    "the search policy; lcbc: the learned baseline, for which --segmenter and --search do not apply)")
    ap.add_argument("--weights", help="lcbc: a weights file of policy.tools.train_lcbc (default: the shipped "
                    "policy/weights/lcbc.pt)")
    ap.add_argument("--execution", default="ensemble", help="lcbc: how its action chunks are played: ensemble "
                    "(ACT's temporal ensemble, default), chunk or step")
    ap.add_argument("--segmenter", default="hsv", help="segmenter name or spec, e.g. hsv, oracle, hsv:positional=false")
    ap.add_argument("--env", default="calvin-like", help="calvin-like (our look-alike, default) or calvin "
                    "(CALVIN's own calvin_env, optional: scenes A-D)")
    ap.add_argument("--protocol", default="tasks", help=f"one of: {', '.join(list_protocols())} (default: tasks)")
    ap.add_argument("--episodes", type=int, help="rollouts per task (tasks) or episodes (neutral, chains); default: "
                    + sizes)
    ap.add_argument("--tasks", help="tasks protocol only: comma-separated subset of tasks")
    ap.add_argument("--limit", type=int, help="stop once the run holds its first K episodes in run order (the tasks "
                    "protocol runs rollout by rollout: K = 34 x R holds R rollouts of every task); the folder keeps "
                    "the full --episodes and a later run without --limit goes on to all of them")
    ap.add_argument("--max-steps", type=int, default=STEP_LIMIT, help=f"steps per subtask (default {STEP_LIMIT})")
    ap.add_argument("--search", default="paper", help="search preset paper|full|ours|ours_dev, with options: "
                    "full:alpha=0.99")
    ap.add_argument("--workers", type=int, default=DEFAULT_WORKERS)
    ap.add_argument("--executor", default="local", help="local (processes on this machine, default) or ray")
    ap.add_argument("--address", help="Ray cluster address, e.g. auto (with --executor ray; default: a local Ray)")
    ap.add_argument("--seed", type=int, default=0, help="episode seed (0: the development seed; 1: reported runs in D)")
    ap.add_argument("--scene", default=TEST_SCENE, help="live scene: a name (A-D, or one in $SIM_SCENE_PATH) or a "
                    f".json path (default {TEST_SCENE}, the unseen one)")
    ap.add_argument("--search-scenes", help="comma-separated scenes whose windows are searched (default: every "
                    "training scene of the data set but the live one)")
    ap.add_argument("--search-live-scene", action="store_true",
                    help="ablation only: allow searching the live scene's own windows (not zero-shot)")
    ap.add_argument("--instructions", default="test", choices=INSTRUCTION_SETS,
                    help="phrasings drawn for the episodes: test (held out, default) or train (validation runs)")
    ap.add_argument("--data", help=f"data-set folder (default {DEFAULT_DATA}, built if missing; with --env calvin "
                    f"{CALVIN_DATA}, recorded by python -m sim.demos.collect --env calvin --out {CALVIN_DATA})")
    ap.add_argument("--build-data", action="store_true",
                    help="build the default data-set preset at --data when it does not exist")
    ap.add_argument("--out", help="run folder (default runs/eval/<segmenter>-<protocol>-<search>-seed<seed>)")
    ap.add_argument("--videos", type=int, default=0, help="save rollout GIFs and traces of the first K episodes")
    ap.add_argument("--shift", default="clean", help="visual shift of the live cameras: a name from sim/shifts (or "
                    "$SIM_SHIFT_PATH), NAME:1 for the lower severity, or a .json path (default: clean)")
    ap.add_argument("--routing", default="router", choices=ROUTINGS,
                    help="router: instructions go through lang's router (default); task: the true task name "
                    "(as the authors' code)")
    return ap


def parse_args(argv=None) -> argparse.Namespace:
    return parser().parse_args(argv)


def main(argv=None) -> int:
    from policy.eval_config import ConfigError, EvalConfig
    from policy.runner import run_eval

    cfg = EvalConfig.from_argv(argv)
    try:
        result = run_eval(cfg)
    except ConfigError as e:  # bad input: the usage, then the message naming the value and the choices (exit 2)
        parser().error(str(e))
    s = result.summary
    lo, hi = s["success_ci95"]
    extra = f", average length {s['avg_len']:.2f}" if "avg_len" in s else ""
    print(f"{result.out}: success {100 * s['success_rate']:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f}) over "
          f"{s['episodes']} episodes{extra}; summary in {result.out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
