"""python -m policy.validate: the validation protocol on the training scenes alone (leave one scene out).

    python -m policy.validate --segmenter hsv --search ours                     # 3 folds x (tasks, neutral)
    python -m policy.validate --segmenter hsv --search ours:switch_margin=0 --tasks-per 3 --neutral 100
    python -m policy.validate --policy lcbc --weights 'runs/lcbc/fold{fold}/weights.pt'   # the learned baseline

Scene D is the test scene: no choice may be made by looking at it. This protocol makes them on
A, B and C only. Each fold holds one training scene out as the live scene and searches the other
two (fold A: live A, search B and C; likewise B and C), on the tasks protocol (``--tasks-per``
rollouts per task, started from the held-out scene's own demonstrations, which are then not
searched) and the neutral protocol (``--neutral`` episodes from symbolic start states). Episodes
draw their phrasings from the train instruction set (``lang/data/train.json``), so the held-out
test phrasings stay unread; they are routed by lang's router as in a reported run.

Every fold and protocol is an ordinary ``policy.eval`` run folder under ``--out`` (``A-tasks``,
``A-neutral``, ...): it streams, resumes after a kill and refuses other settings. At the end
``validation.json`` and ``validation.md`` in ``--out`` give the success per fold and pooled over
the folds, per protocol and both together, with 95 % Wilson intervals.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from policy.summary import is_learned
from sim.defaults import DEFAULT_DATA, STEP_LIMIT, TRAINING_SCENES

FOLDS = TRAINING_SCENES
PROTOCOLS = ("tasks", "neutral")
DEFAULTS = {"tasks_per": 3, "neutral": 100}
MIN = {"tasks_per": 3, "neutral": 100}  # the protocol's floor: fewer is a smoke run, said so in the report


def run_folder(out: Path, fold: str, protocol: str) -> Path:
    return Path(out) / f"{fold}-{protocol}"


def fold_config(segmenter: str, search: str, fold: str, folds, protocol: str, n: int, seed: int, data: str,
                workers: int, max_steps: int, out: Path, tasks: str | None = None, policy: str = "search",
                weights: str | None = None, execution: str = "ensemble"):
    """The EvalConfig of one fold and protocol. The learned policy (``policy`` lcbc) runs the fold's
    weights, ``weights`` with ``{fold}`` replaced by the fold's scene: trained on the other scenes
    (the runner refuses weights trained on the live scene)."""
    from policy.eval_config import EvalConfig
    from policy.policies import get_policy_kind
    from policy.protocols import get_protocol

    others = tuple(s for s in folds if s != fold)
    who = (dict(weights=weights.format(fold=fold), execution=execution) if get_policy_kind(policy).learned
           else dict(segmenter=segmenter, search=search, search_scenes=others))
    return EvalConfig(policy=policy, **who, scene=fold, protocol=protocol, episodes=n, instructions="train",
                      seed=seed, data=data, workers=workers, max_steps=max_steps,
                      out=str(run_folder(out, fold, protocol)),
                      tasks=tasks if tasks and get_protocol(protocol).per_task else None)


def read_fold(folder: Path) -> list[dict]:
    """The finished episodes of a run folder, live or kept (results/runs/..., episodes gzipped); [] when
    it has none. Read only."""
    from policy.run_folder import read_episodes

    seen: dict[int, dict] = {}
    for r in read_episodes(folder):
        seen.setdefault(r["id"], r)  # the first row of an id, as the run folder's reader keeps it
    return list(seen.values())


def outcomes(out: Path, folds=FOLDS, protocols=PROTOCOLS) -> dict[str, bool]:
    """``"A/tasks/17" -> success`` for every finished episode of a validation folder: the keys pair
    the episodes of two settings run with the same protocol sizes and seed."""
    res = {}
    for fold in folds:
        for protocol in protocols:
            for r in read_fold(run_folder(out, fold, protocol)):
                res[f"{fold}/{protocol}/{r['id']}"] = bool(r["success"])
    return res


def _rate(wins: int, n: int) -> dict[str, Any]:
    from policy.stats import wilson

    return {"successes": wins, "episodes": n, "rate": wins / n if n else None, "ci95": list(wilson(wins, n))}


def summarize(out: Path, folds=FOLDS, planned: dict[str, int] | None = None) -> dict[str, Any]:
    """Per fold and pooled success (95 % Wilson intervals), per protocol and both together."""
    res = outcomes(out, folds, tuple(planned) if planned else PROTOCOLS)
    table: dict[str, Any] = {"per_fold": {}, "pooled": {}}
    for fold in folds:
        table["per_fold"][fold] = {}
        for protocol in (*PROTOCOLS, "both"):
            sel = [v for k, v in res.items()
                   if k.startswith(f"{fold}/") and (protocol == "both" or f"/{protocol}/" in k)]
            table["per_fold"][fold][protocol] = _rate(sum(sel), len(sel))
    for protocol in (*PROTOCOLS, "both"):
        sel = [v for k, v in res.items() if protocol == "both" or f"/{protocol}/" in k]
        table["pooled"][protocol] = _rate(sum(sel), len(sel))
    if planned:
        table["planned_episodes"] = planned
        table["complete"] = all(table["per_fold"][f][p]["episodes"] >= planned_n(planned, p, f, out)
                                for f in folds for p in planned)
    return table


def planned_n(planned: dict[str, int], protocol: str, fold: str, out: Path) -> int:
    """Episodes a fold's run of ``protocol`` should hold: per task for tasks, so read off its config."""
    if protocol != "tasks":
        return planned[protocol]
    cfg = run_folder(out, fold, protocol) / "config.json"
    tasks = json.loads(cfg.read_text()).get("tasks") if cfg.is_file() else None
    from sim.tasks import TASKS

    return planned[protocol] * len(tasks or TASKS)


def markdown(s: dict[str, Any]) -> str:
    def pct(r) -> str:
        if r["rate"] is None:
            return "-"
        return f"{100 * r['rate']:.1f} % [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}] (n={r['episodes']})"

    learned = is_learned(s)
    who = (f"{s['policy']} ({s['search']}), weights `{s['weights']}`" if learned
           else f"{s['segmenter']}, search `{s['search']}`")
    how = ("trained on the other two" if learned else "search the other two")
    L = [f"# Validation: {who}, seed {s['seed']}", "",
         f"Made by `{s['command']}`. Leave one training scene out: live in the fold's scene, {how}; phrasings "
         "from the train set. Scene D is not used.", ""]
    if not s.get("complete", True):
        L += ["**PARTIAL**: not every fold holds its planned episodes yet.", ""]
    if s.get("smoke"):
        L += ["**SMOKE RUN**: fewer episodes, tasks or protocols than the protocol's floor "
              f"({MIN['tasks_per']} rollouts per task and {MIN['neutral']} neutral episodes per fold).", ""]
    L += ["| fold (live scene; searched) | tasks | neutral | both |", "|---|---|---|---|"]
    for fold, row in s["per_fold"].items():
        others = ",".join(f for f in s["folds"] if f != fold)
        L.append(f"| {fold}; {others} | " + " | ".join(pct(row[p]) for p in (*PROTOCOLS, "both")) + " |")
    L.append("| **pooled** | " + " | ".join(f"**{pct(s['pooled'][p])}**" for p in (*PROTOCOLS, "both")) + " |")
    return "\n".join(L) + "\n"


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m policy.validate", description=__doc__.splitlines()[0])
    ap.add_argument("--segmenter", default="hsv", help="segmenter name or spec (default hsv)")
    ap.add_argument("--search", default="ours",
                    help="search preset with options, e.g. ours:switch_margin=0 (default ours)")
    ap.add_argument("--policy", default="search",
                    help="search (default) or lcbc (the learned baseline, with --weights)")
    ap.add_argument("--weights", help="lcbc: the weights of each fold, a path with {fold} in it, e.g. "
                    "runs/lcbc/fold{fold}/weights.pt (python -m policy.tools.train_lcbc --fold A writes them)")
    ap.add_argument("--execution", default="ensemble", help="lcbc: ensemble (default), chunk or step")
    ap.add_argument("--tasks-per", type=int, default=DEFAULTS["tasks_per"],
                    help=f"tasks protocol: rollouts per task and fold (default and minimum {MIN['tasks_per']})")
    ap.add_argument("--neutral", type=int, default=DEFAULTS["neutral"],
                    help=f"neutral protocol: episodes per fold (default and minimum {MIN['neutral']})")
    ap.add_argument("--folds", default=",".join(FOLDS), help="held-out training scenes, one fold each (default A,B,C)")
    ap.add_argument("--protocols", default=",".join(PROTOCOLS), help="tasks, neutral or both (default: both)")
    ap.add_argument("--tasks", help="tasks protocol: a comma-separated subset of tasks (a quick look; default all)")
    ap.add_argument("--seed", type=int, default=0, help="the development seed (default 0)")
    ap.add_argument("--max-steps", type=int, default=STEP_LIMIT)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--data", default=DEFAULT_DATA)
    ap.add_argument("--out", help="validation folder (default runs/validate/<segmenter>-<search>-seed<seed>)")
    return ap


def parse_args(argv=None) -> argparse.Namespace:
    return parser().parse_args(argv)


def _fail(msg: str) -> int:
    """Bad input: argparse's error (the usage, then the message naming the value and the choices; exit 2)."""
    parser().error(msg)


def default_out(segmenter: str, search: str, seed: int) -> Path:
    from policy.run_folder import slug as _slug

    return Path(f"runs/validate/{_slug(segmenter)}-{_slug(search)}-seed{seed}")


def check_folds(text: str) -> list[str]:
    from sim.scene_spec import training_scenes

    folds = training_scenes(text)
    if len(folds) < 2:
        raise ValueError(f"--folds {text!r}: leave-one-scene-out needs at least two training scenes")
    return folds


def validate(segmenter: str = "hsv", search: str = "ours", *, folds=FOLDS, tasks_per: int = DEFAULTS["tasks_per"],
             neutral: int = DEFAULTS["neutral"], protocols=PROTOCOLS, seed: int = 0, data: str = DEFAULT_DATA,
             workers: int = 2, max_steps: int = STEP_LIMIT, out: str | Path | None = None, tasks: str | None = None,
             policy: str = "search", weights: str | None = None, execution: str = "ensemble",
             command: str | None = None) -> dict[str, Any]:
    """Run the validation protocol (every fold and protocol through policy.runner.run_eval) and write
    validation.json / validation.md in ``out``; returns validation.json's content. Bad settings raise
    ValueError (policy.eval_config.ConfigError) naming the value, before anything is written."""
    from types import SimpleNamespace

    from policy.runner import run_eval

    folds = check_folds(",".join(folds) if not isinstance(folds, str) else folds)
    for name, v in (("tasks_per", tasks_per), ("neutral", neutral), ("max_steps", max_steps), ("workers", workers)):
        if v < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {v}")
    if is_learned({"policy": policy}):
        if not weights or "{fold}" not in weights:
            raise ValueError(f"--policy {policy} needs --weights with {{fold}} in the path (each fold has its own "
                             f"weights, trained without its scene), got {weights!r}")
    elif weights:
        raise ValueError("--weights applies to --policy lcbc only")
    protocols = [p.strip() for p in (protocols.split(",") if isinstance(protocols, str) else protocols) if p.strip()]
    bad = [p for p in protocols if p not in PROTOCOLS]
    if bad or not protocols:
        raise ValueError(f"--protocols {','.join(protocols)!r}: choose from {', '.join(PROTOCOLS)}")
    who = (policy, execution) if is_learned({"policy": policy}) else (segmenter, search)
    out = Path(out) if out else default_out(*who, seed)
    sizes = {p: {"tasks": tasks_per, "neutral": neutral}[p] for p in PROTOCOLS if p in protocols}
    configs = [(fold, protocol, fold_config(segmenter, search, fold, folds, protocol, sizes[protocol], seed, data,
                                            workers, max_steps, out, tasks, policy, weights, execution))
               for fold in folds for protocol in sizes]
    for cfg in (c for _, _, c in configs):
        cfg.resolve()  # every fold's settings checked before the first episode runs
    for fold, protocol, cfg in configs:
        print(f"fold {fold} ({protocol}): live scene {fold}, searching {','.join(f for f in folds if f != fold)}",
              file=sys.stderr)
        run_eval(cfg)
    args = SimpleNamespace(policy=policy, segmenter=segmenter, search=search, weights=weights, execution=execution,
                           seed=seed, max_steps=max_steps, tasks=tasks)
    write(out, args, folds, sizes, command=command)
    return json.loads((out / "validation.json").read_text())


def main(argv=None) -> int:
    import shlex

    args = parse_args(argv)
    command = "python -m policy.validate " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    try:
        s = validate(args.segmenter, args.search, folds=args.folds, tasks_per=args.tasks_per, neutral=args.neutral,
                     protocols=args.protocols, seed=args.seed, data=args.data, workers=args.workers,
                     max_steps=args.max_steps, out=args.out, tasks=args.tasks, policy=args.policy,
                     weights=args.weights, execution=args.execution, command=command)
    except ValueError as e:
        return _fail(str(e))
    who = (args.policy, args.execution) if is_learned({"policy": args.policy}) else (args.segmenter, args.search)
    out = Path(args.out) if args.out else default_out(*who, args.seed)
    b = s["pooled"]["both"]
    print(f"{out}: pooled success {100 * b['rate']:.1f} % (95 % CI {100 * b['ci95'][0]:.1f}-{100 * b['ci95'][1]:.1f}) "
          f"over {b['episodes']} episodes; {out / 'validation.md'}")
    return 0


def write(out: Path, args, folds, sizes: dict[str, int], argv=None, command: str | None = None) -> None:
    import shlex

    from sim.cache import atomic_write_text

    s = summarize(out, folds, sizes)
    if command is None:
        command = "python -m policy.validate " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    learned = is_learned({"policy": getattr(args, "policy", "search")})
    s = {"policy": getattr(args, "policy", "search"), "segmenter": "none" if learned else args.segmenter,
         "search": args.execution if learned else args.search, "weights": args.weights if learned else None,
         "seed": args.seed, "folds": list(folds),
         "max_steps": args.max_steps, "command": command.strip(), **s,
         "protocols": list(sizes), "tasks": args.tasks,
         "smoke": (bool(args.tasks) or sizes.get("tasks", 99) < MIN["tasks_per"]
                   or sizes.get("neutral", 999) < MIN["neutral"] or set(sizes) != set(PROTOCOLS))}
    atomic_write_text(out / "validation.json", json.dumps(s, indent=1) + "\n")
    atomic_write_text(out / "validation.md", markdown(s))


if __name__ == "__main__":
    sys.exit(main())
