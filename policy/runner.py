"""Run one evaluation: ``run_eval(cfg)`` with a ``policy.eval_config.EvalConfig``; the one way every
tool (eval, validate, sweep, scaling, shift_runs, experiment files) runs episodes.

    from policy.eval_config import EvalConfig
    from policy.runner import run_eval
    result = run_eval(EvalConfig(segmenter="hsv", search="ours", protocol="neutral", episodes=100, seed=1))
    result.summary["success_rate"], result.out

The config is resolved (validated, every spec parsed) once; the default data set is built if it is
missing; the run folder (``policy.run_folder``) is checked against the config, resumed where it
stopped and refused where it holds other settings. Worker processes (``sim.executor``: local
processes or Ray) get a ``WorkerSetup`` and build their environment and policy from it once.
Bad settings raise ``ConfigError`` (a ValueError) before anything is written.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from policy.eval_config import ConfigError, EvalConfig, ResolvedEval


@dataclass(frozen=True)
class RunResult:
    out: Path
    summary: dict[str, Any]
    done: int  # episodes the folder holds
    planned: int  # episodes of the whole run


@dataclass(frozen=True)
class WorkerSetup:
    """What a worker needs, parsed once in the main process (picklable)."""

    cfg: EvalConfig
    prepared: Any  # policy.policies.base.Prepared
    scene: str  # the live scene's name
    search_scenes: tuple[str, ...] | None
    shift: Any  # sim.shift_spec.Shift, None when clean
    video_dir: str | None
    trace_dir: str | None


# ----------------------------------------------------------------------------------------- workers
_worker: dict[str, Any] = {}
_SETUPS: dict[EvalConfig, Any] = {}  # this process's parsed policy setups, by config: each parsed once


def policy_setup(cfg: EvalConfig):
    """The PolicySetup of ``cfg``, parsed once per process (a worker run in the main process reuses the
    main process's)."""
    key = _setup_key(cfg)
    if key not in _SETUPS:
        from policy.policies import get_policy_kind

        _SETUPS[key] = get_policy_kind(cfg.policy).parse(cfg)
    return _SETUPS[key]


def _setup_key(cfg: EvalConfig) -> EvalConfig:
    """The config without how its run is made (folder, workers, videos, executor): what a setup depends on."""
    return replace(cfg, out=None, workers=1, videos=0, executor="local", address=None)


def _remember(run: ResolvedEval) -> None:
    _SETUPS[_setup_key(run.cfg)] = run.setup


def _init_worker(w: WorkerSetup) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from policy.factory import make_env

    setup = policy_setup(w.cfg)
    policy = setup.make(w.prepared, scene=w.scene, search_scenes=w.search_scenes, search_live=w.cfg.search_live_scene)
    _worker.update(env=make_env(w.cfg.scene, setup.segmenter, shift=w.shift, env=w.cfg.env), policy=policy,
                   max_steps=w.cfg.max_steps, videos=w.cfg.videos, video_dir=w.video_dir, trace_dir=w.trace_dir)


def _run_one(job) -> dict:
    from policy.protocols import run_episode

    ep, routes = job
    w = _worker
    frames: list = []
    record = ep.id < w["videos"] and w["video_dir"] is not None
    result = run_episode(w["env"], w["policy"], ep, routes, w["max_steps"], frames.append if record else None)
    row = result.as_dict()
    if record:
        from policy.media import save_trace_plot, save_video
        from sim.cache import atomic_write_text

        save_video(Path(w["video_dir"]) / f"episode_{ep.id:05d}.gif", frames)
        save_trace_plot(Path(w["trace_dir"]) / f"episode_{ep.id:05d}.png", result.traces, row)
        atomic_write_text(Path(w["trace_dir"]) / f"episode_{ep.id:05d}.json",
                          json.dumps({"episode": row, "traces": result.traces}, default=float))
    return row


# ----------------------------------------------------------------------------------------- data
def ensure_data(data: Path, workers: int) -> None:
    """Build the default data set at ``data`` unless a complete one is there (ours with every recording
    its settings call for, or a real CALVIN folder); an interrupted build is finished with the settings
    it was started with. A ValueError says why one cannot be (another instruction set)."""
    from sim.demos import collect

    status = collect.is_complete(data)
    calvin = (data / "training" / "lang_annotations" / "auto_lang_ann.npy").is_file()
    if status or (status is None and calvin):
        return
    if status is False:
        print(f"{data}: finishing the interrupted data set first, with the settings it was started with; it "
              "resumes if interrupted.", file=sys.stderr)
        collect.resume(data, workers)
        return
    print(f"{data}: no data set there: building the default one first (python -m sim.demos.collect --out {data}); "
          "it resumes if interrupted.", file=sys.stderr)
    collect.build(data, collect.default_settings(), workers=workers,
                  command=f"python -m sim.demos.collect --out {data} --workers {workers}")


def instructions(which: str) -> dict[str, list[str]]:
    """The phrasings episodes draw from: ``test`` (held out; reported runs) or ``train`` (validation runs)."""
    from lang.instructions import TEST_PATH, TRAIN_PATH, load_instructions

    return load_instructions(TEST_PATH if which == "test" else TRAIN_PATH)


def routes_of(eps, routing: str) -> dict[str, str]:
    """instruction -> routed task, for every instruction of the run (routed once, in this process)."""
    texts = sorted({i for e in eps for i in e.instructions})
    if routing == "task":
        by_text = {i: t for e in eps for t, i in zip(e.tasks, e.instructions)}
        return {i: by_text[i] for i in texts}
    import torch

    torch.set_num_threads(1)
    from lang import get_router

    router = get_router()
    return {i: task for i, (task, _) in zip(texts, router.route_batch(texts))}


# ----------------------------------------------------------------------------------------- the run
def plan(cfg: EvalConfig | ResolvedEval) -> tuple[ResolvedEval, dict, list, dict[str, str], dict[int, dict]]:
    """Resolve ``cfg``, build the data set if needed and read the run folder: (run, config.json's content,
    the episodes in run order up to the limit, their routes, the finished rows by id). Writes nothing in
    the run folder; a stale row (routed otherwise now) is moved aside."""
    from policy import run_folder as rf
    from policy.run_config import data_identity

    run = cfg if isinstance(cfg, ResolvedEval) else cfg.resolve()
    _remember(run)
    cfg = run.cfg
    try:
        rf.check_folder(run.out, run.run_config)
        ensure_data(run.data, cfg.workers)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if run.search_scenes:
        from sim.dataset import CalvinSplit

        have = sorted({w.scene for w in CalvinSplit(run.data / "training").windows if w.scene})
        bad = [x for x in run.search_scenes if x not in have]
        if bad:
            raise ConfigError(f"--search-scenes: scene(s) {', '.join(bad)} not in the data set {run.data}; "
                              f"its training scenes: {', '.join(have)}")
    try:
        eps = run.protocol.episodes(run.episodes, cfg.seed, run.data, instructions(cfg.instructions), cfg.tasks,
                                    run.scene)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    routes = routes_of(eps, cfg.routing)
    rc = replace(run.run_config, data_identity=data_identity(run.data, run.read_splits()))
    run = replace(run, run_config=rc)
    config = rc.as_json()
    try:
        rf.check_data(run.out, config, run.data)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    results = run.out / rf.RESULT_FILE
    done = {r["id"]: r for r in rf.read_rows(results)}
    stale = rf.rerouted(done.values(), routes)
    if stale:
        print(f"{run.out}: {len(stale)} finished episodes were routed differently by the router of their time "
              f"(e.g. {stale[0]['instructions']} -> {stale[0]['routed']}); they run again, and the old rows are kept "
              f"in {rf.STALE_FILE}", file=sys.stderr)
        rf.drop_rows(results, run.out / rf.STALE_FILE, {r["id"] for r in stale})
        done = {r["id"]: r for r in rf.read_rows(results)}
    ordered = sorted(eps, key=run.protocol.run_order(run.episodes))
    if cfg.limit is not None:
        ordered = ordered[:cfg.limit]
    return run, config, ordered, routes, done


def run_eval(cfg: EvalConfig | ResolvedEval, *, quiet: bool = False) -> RunResult:
    """Run (or resume, or only re-read) the evaluation ``cfg``; see the module's docstring."""
    from tqdm import tqdm

    from policy import run_folder as rf
    from sim.executor import parallel_map

    run, config, ordered, routes, done = plan(cfg)
    cfg = run.cfg
    planned = run.protocol.planned(run.episodes, cfg.tasks)
    todo = [e for e in ordered if e.id not in done]
    # a per-task run of a few tasks indexes only the windows of the tasks its instructions route to
    needed = None
    if run.protocol.per_task and cfg.tasks:
        needed = sorted({t for t in routes.values() if t != "unknown"}) or list(cfg.tasks)
    try:
        prepared = run.setup.prepare(cfg, run.data, scene=run.scene, tasks=needed, search_scenes=run.search_scenes,
                                     todo=bool(todo))
    except ValueError as e:
        raise ConfigError(str(e)) from None
    rf.write_config(run.out, config)
    label = run.setup.label()
    limit = f" (this time up to the first {len(ordered)})" if cfg.limit is not None else ""
    if not quiet:
        print(f"{cfg.protocol} in scene {run.scene}: {planned} episodes{limit}, {len(done)} already done; "
              f"{prepared.description}", file=sys.stderr)
    video_dir = str(run.out / "videos") if cfg.videos else None
    trace_dir = str(run.out / "traces") if cfg.videos else None
    for d in filter(None, (video_dir, trace_dir)):
        Path(d).mkdir(parents=True, exist_ok=True)
    setup = WorkerSetup(cfg, prepared, run.scene, run.search_scenes, None if run.shift.clean else run.shift,
                        video_dir, trace_dir)
    jobs = [(e, {i: routes[i] for i in e.instructions}) for e in todo]
    wall_before, t0 = rf.previous_wall(run.out), time.perf_counter()
    old_summary = run.out / "summary.json"

    def summarise() -> None:
        rf.write_summary(run.out, config, done.values(), wall_before + time.perf_counter() - t0, cfg.workers, label,
                         planned=planned, command=cfg.command())

    bar = tqdm(total=len(ordered), initial=len(ordered) - len(todo), unit="ep", desc=f"{cfg.protocol} ({label})",
               disable=quiet)
    wins = sum(bool(r["success"]) for r in done.values())
    with open(run.out / rf.RESULT_FILE, "a") as f:
        for row in parallel_map(_run_one, jobs, workers=cfg.workers, executor=cfg.executor, address=cfg.address,
                                initializer=_init_worker, initargs=(setup,)):
            rf.append_row(f, row)
            done[row["id"]] = row
            wins += bool(row["success"])
            bar.update(1)
            bar.set_postfix(success=f"{wins}/{len(done)}")
            if len(done) % rf.SUMMARY_EVERY == 0 and len(done) < planned:
                summarise()  # a partial summary, so that a long run can be looked at (and reported) as it goes
    bar.close()
    if todo or not rf.summary_holds(old_summary, len(done)):  # a re-read leaves its summary (wall, command) as is
        summarise()
    return RunResult(run.out, json.loads(old_summary.read_text()), len(done), planned)
