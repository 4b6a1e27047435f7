"""python -m policy.eval: evaluate the search policy with a segmenter on one protocol in a live scene (default D).

    python -m policy.eval --segmenter hsv                       # protocol tasks, 34 x 10 rollouts
    python -m policy.eval --segmenter hsv --scene A --search-scenes B,C   # a held-out training scene
    python -m policy.eval --segmenter hsv --protocol chains --episodes 100 --workers 2
    python -m policy.eval --segmenter hsv --protocol chains --executor ray --address auto --workers 64
    python -m policy.eval --policy lcbc --protocol neutral      # the learned baseline (shipped weights)

A run folder (``--out``, default runs/eval/<segmenter>-<protocol>-<search>-seed<seed>) receives
config.json, episodes.jsonl (one line per finished episode, appended as episodes end), and at the
end summary.json and summary.md. A rerun with the same settings continues: finished episodes are
kept, a half-written last line is dropped, nothing is duplicated. Finished episodes whose
instructions the router now routes otherwise (it was refitted since) are run again; their old
rows move to episodes.rerouted.jsonl. When the default data set (``data/calvin_like``) does not
exist, it is built first (``python -m sim.demos.collect``); any other ``--data`` must exist (or pass
``--build-data`` to build the default preset there).

The live scene (``--scene``: a name or a .json path, through sim's scene loader) and the searched
scenes (``--search-scenes``, default every training scene of the data set but the live one) are
options; the live scene's own windows are never searched unless ``--search-live-scene`` says so.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

DEFAULT_DATA = "data/calvin_like"
CALVIN_DATA = "data/calvin_env"  # --env calvin's default: recorded in calvin_env (python -m sim.demos.collect --env calvin)
RESULT_FILE = "episodes.jsonl"
STALE_FILE = "episodes.rerouted.jsonl"  # rows set aside because the router now routes them otherwise
SUMMARY_EVERY = 20  # episodes between partial summaries

_worker: dict[str, Any] = {}


# ----------------------------------------------------------------------------------------- workers
def _init_worker(index_folder: str, spec: str, search: str, max_steps: int, video_dir: str | None,
                 videos: int, trace_dir: str | None, scene: str = "D", search_scenes=None,
                 search_live: bool = False, shift=None, policy_kind: str = "search", weights: str | None = None,
                 execution: str = "ensemble", env: str = "calvin-like") -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from policy.factory import make_env, make_policy
    from segmenters.registry import from_spec

    if policy_kind == "search":
        segmenter = from_spec(spec)
        policy = make_policy("search", index=index_folder, segmenter=segmenter, search=search, scene=scene,
                             search_scenes=search_scenes, search_live=search_live)
    else:
        segmenter = None
        policy = make_policy(policy_kind, weights=weights, scene=scene, search_live=search_live, execution=execution)
    _worker.update(
        env=make_env(scene, segmenter, shift=shift, env=env), policy=policy,
        max_steps=max_steps, video_dir=video_dir, videos=videos, trace_dir=trace_dir)


def _run_one(args) -> dict:
    from policy.protocols import run_episode

    ep, routes = args
    w = _worker
    frames: list = []
    record = ep.id < w["videos"] and w["video_dir"] is not None
    recorder = frames.append if record else None
    result = run_episode(w["env"], w["policy"], ep, routes, w["max_steps"], recorder)
    row = result.as_dict()
    if record:
        from policy.media import save_trace_plot, save_video

        save_video(Path(w["video_dir"]) / f"episode_{ep.id:05d}.gif", frames)
        save_trace_plot(Path(w["trace_dir"]) / f"episode_{ep.id:05d}.png", result.traces, row)
        from sim.cache import atomic_write_text

        atomic_write_text(Path(w["trace_dir"]) / f"episode_{ep.id:05d}.json",
                          json.dumps({"episode": row, "traces": result.traces}, default=float))
    return row


# ----------------------------------------------------------------------------------------- results
def read_rows(path: Path) -> list[dict]:
    """Finished episodes in ``path``; a truncated last line (a killed run) is dropped and the file repaired."""
    if not path.is_file():
        return []
    rows, good = [], 0
    raw = path.read_bytes()
    for line in raw.splitlines(keepends=True):
        try:
            if not line.endswith(b"\n"):
                raise ValueError("unterminated")
            rows.append(json.loads(line))
            good += len(line)
        except ValueError:
            break
    if good != len(raw):
        with open(path, "r+b") as f:
            f.truncate(good)
    seen, unique = set(), []
    for r in rows:
        if r["id"] not in seen:
            seen.add(r["id"])
            unique.append(r)
    return unique


def rerouted(rows, routes: dict[str, str]) -> list[dict]:
    """Rows whose reached subtasks were routed otherwise than ``routes`` route them now (the router
    changed since they ran); subtasks after a failure were never run, so their routes do not count."""
    out = []
    for r in rows:
        reached = min(len(r["instructions"]), int(r["completed"]) + 1)
        if [routes.get(i) for i in r["instructions"][:reached]] != list(r["routed"][:reached]):
            out.append(r)
    return out


def drop_rows(path: Path, stale_path: Path, ids: set[int]) -> None:
    """Move the rows with ``ids`` from ``path`` to the end of ``stale_path`` (which keeps them all)."""
    from sim.cache import atomic_write_text

    rows = read_rows(path)
    with open(stale_path, "a") as f:
        for r in rows:
            if r["id"] in ids:
                append_row(f, r)
    atomic_write_text(path, "".join(json.dumps(r) + "\n" for r in rows if r["id"] not in ids))


def append_row(f, row: dict) -> None:
    f.write(json.dumps(row) + "\n")
    f.flush()
    os.fsync(f.fileno())


# ----------------------------------------------------------------------------------------- main
def parser() -> argparse.ArgumentParser:
    from policy.protocols import DEFAULT_EPISODES, PROTOCOLS

    ap = argparse.ArgumentParser(prog="python -m policy.eval", description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default="search", help="search (default: the search policy) or lcbc (the learned "
                    "baseline; --segmenter and --search do not apply)")
    ap.add_argument("--weights", help="lcbc: a weights file of policy.tools.train_lcbc (default: the shipped "
                    "policy/weights/lcbc.pt)")
    ap.add_argument("--execution", default="ensemble", help="lcbc: how its action chunks are played: ensemble "
                    "(ACT's temporal ensemble, default), chunk or step")
    ap.add_argument("--segmenter", default="hsv", help="segmenter name or spec, e.g. hsv, oracle, hsv:positional=false")
    ap.add_argument("--env", default="calvin-like", help="calvin-like (our look-alike, default) or calvin (CALVIN's own "
                    "calvin_env, optional: scenes A-D)")
    ap.add_argument("--protocol", default="tasks", help=f"one of: {', '.join(PROTOCOLS)} (default: tasks)")
    ap.add_argument("--episodes", type=int, help="rollouts per task (tasks) or episodes (neutral, chains); default: "
                    + ", ".join(f"{k} {v}" for k, v in DEFAULT_EPISODES.items()))
    ap.add_argument("--tasks", help="tasks protocol only: comma-separated subset of tasks")
    ap.add_argument("--limit", type=int, help="stop once the run holds its first K episodes in run order (the tasks "
                    "protocol runs rollout by rollout: K = 34 x R holds R rollouts of every task); the folder keeps "
                    "the full --episodes and a later run without --limit goes on to all of them")
    ap.add_argument("--max-steps", type=int, default=360, help="steps per subtask (default 360)")
    ap.add_argument("--search", default="paper", help="search preset paper|full, with options: full:alpha=0.99")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--executor", default="local", help="local (processes on this machine, default) or ray")
    ap.add_argument("--address", help="Ray cluster address, e.g. auto (with --executor ray; default: a local Ray)")
    ap.add_argument("--seed", type=int, default=0, help="episode seed (0: the development seed; 1: reported runs in D)")
    ap.add_argument("--scene", default="D", help="live scene: a name (A-D, or one in $SIM_SCENE_PATH) or a .json path "
                    "(default D, the unseen one)")
    ap.add_argument("--search-scenes", help="comma-separated scenes whose windows are searched (default: every "
                    "training scene of the data set but the live one)")
    ap.add_argument("--search-live-scene", action="store_true",
                    help="ablation only: allow searching the live scene's own windows (not zero-shot)")
    ap.add_argument("--instructions", default="test", choices=("test", "train"),
                    help="phrasings drawn for the episodes: test (held out, default) or train (validation runs)")
    ap.add_argument("--data", help=f"data-set folder (default {DEFAULT_DATA}, built if missing; with --env calvin "
                    f"{CALVIN_DATA}, recorded by python -m sim.demos.collect --env calvin --out {CALVIN_DATA})")
    ap.add_argument("--build-data", action="store_true",
                    help="build the default data-set preset at --data when it does not exist")
    ap.add_argument("--out", help="run folder (default runs/eval/<segmenter>-<protocol>-<search>-seed<seed>)")
    ap.add_argument("--videos", type=int, default=0, help="save rollout GIFs and traces of the first K episodes")
    ap.add_argument("--shift", default="clean", help="visual shift of the live cameras: a name from sim/shifts (or "
                    "$SIM_SHIFT_PATH), NAME:1 for the lower severity, or a .json path (default: clean)")
    ap.add_argument("--routing", default="router", choices=("router", "task"),
                    help="router: instructions go through lang's router (default); task: the true task name "
                    "(as the authors' code)")
    return ap


def parse_args(argv=None) -> argparse.Namespace:
    return parser().parse_args(argv)


def _fail(msg: str) -> int:
    """Bad input: argparse's error (the usage, then the message naming the value and the choices; exit 2)."""
    parser().error(msg)


def _slug(spec: str) -> str:
    """A spec such as ``full:alpha=0.99`` as a folder-name part (``full_alpha-0.99``)."""
    return spec.replace(":", "_").replace(",", "_").replace("=", "-").replace("/", "-")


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


def main(argv=None) -> int:
    args = parse_args(argv)
    from policy.config import parse_search
    from policy.protocols import DEFAULT_EPISODES, check_protocol

    try:
        check_protocol(args.protocol)
        from policy.factory import check_policy

        check_policy(args.policy)
        from segmenters.registry import from_spec

        segmenter = from_spec(args.segmenter) if args.policy == "search" else None
        search = parse_search(args.search)
        from sim.executor import check_executor

        check_executor(args.executor, args.address)
        from policy.factory import check_env

        check_env(args.env)
        if args.env == "calvin":
            from sim.calvin import calvin_missing, check_scene

            why = calvin_missing()
            if why:
                raise ValueError(f"--env calvin: {why}")
            check_scene(args.scene)
            if args.shift != "clean":
                raise ValueError("--env calvin: visual shifts apply to the look-alike only")
    except ValueError as e:
        return _fail(str(e))
    learned = args.policy != "search"
    policy_identity = None
    if learned:
        from policy.lcbc.policy import DEFAULT_WEIGHTS, EXECUTIONS, weights_identity

        if args.execution not in EXECUTIONS:
            return _fail(f"--execution {args.execution!r}: choose one of {', '.join(EXECUTIONS)}")
        args.weights = str(Path(args.weights or DEFAULT_WEIGHTS))
        try:
            policy_identity = {**weights_identity(args.weights), "execution": args.execution}
        except ValueError as e:
            return _fail(f"--weights: {e}")
    elif args.weights or args.execution != "ensemble":
        return _fail("--weights and --execution apply to --policy lcbc only")
    for name in ("max_steps", "workers"):
        if getattr(args, name) < 1:
            return _fail(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.episodes is not None and args.episodes < 1:
        return _fail(f"--episodes must be >= 1, got {args.episodes}")
    if args.videos < 0:
        return _fail(f"--videos must be >= 0, got {args.videos}")
    if args.limit is not None and args.limit < 1:
        return _fail(f"--limit must be >= 1, got {args.limit}")
    tasks = None
    if args.tasks:
        from sim.tasks import TASKS

        if args.protocol != "tasks":
            return _fail("--tasks applies to --protocol tasks only")
        tasks = tuple(t.strip() for t in args.tasks.split(",") if t.strip())
        bad = [t for t in tasks if t not in TASKS]
        if bad:
            return _fail(f"unknown task(s) {bad}; choose from: {', '.join(TASKS)}")
    try:
        from policy.protocols import scene_name

        scene = scene_name(args.scene)
    except (ValueError, FileNotFoundError) as e:
        return _fail(f"--scene: {e}")
    search_scenes = None
    if args.search_scenes is not None:
        try:
            search_scenes = sorted({scene_name(x.strip()) if x.strip().endswith(".json") else x.strip()
                                    for x in args.search_scenes.split(",") if x.strip()})
        except (ValueError, FileNotFoundError) as e:
            return _fail(f"--search-scenes: {e}")
        if not search_scenes:
            return _fail("--search-scenes is empty; give scenes such as A,B")
        if learned:
            return _fail("--search-scenes applies to the search policy; the learned one's scenes are those its weights "
                         "were trained on")
        if scene in search_scenes and not args.search_live_scene:
            return _fail(f"--search-scenes {','.join(search_scenes)} includes the live scene {scene}: searching its "
                         "windows is not zero-shot (pass --search-live-scene for an ablation)")
    try:
        from sim.shift_spec import load_shift

        shift = load_shift(args.shift)
    except ValueError as e:
        return _fail(f"--shift: {e}")
    if args.data is None:
        args.data = CALVIN_DATA if args.env == "calvin" else DEFAULT_DATA
    data = Path(args.data)
    if args.env == "calvin" and not (data / "training").is_dir():
        return _fail(f"--data {args.data}: no data set recorded in calvin_env there. Record one with python -m "
                     f"sim.demos.collect --env calvin --out {args.data} (real CALVIN data: give its task_ABC_D folder)")
    if not _is_default_data(data) and not args.build_data and not (data.is_dir() and any(data.iterdir())):
        return _fail(f"--data {args.data}: no data set there. Build one with python -m sim.demos.collect --out {args.data} "
                     f"(or pass --build-data to build the default preset there); the default data set is {DEFAULT_DATA}")
    if (data / "training").is_dir():
        from sim.dataset import dataset_env

        recorded = dataset_env(data / "training")
        if recorded != args.env:
            return _fail(f"--data {args.data} was recorded in {recorded} but --env is {args.env}: the search would copy "
                         f"another simulator's actions (record one with python -m sim.demos.collect --env {args.env})")
    if learned and scene in policy_identity["scenes"] and not args.search_live_scene:
        return _fail(f"--weights {args.weights} were trained on scene {scene} (scenes "
                     f"{', '.join(policy_identity['scenes'])}): running there is not zero-shot (pass --search-live-scene "
                     "for an ablation)")
    n = args.episodes or DEFAULT_EPISODES[args.protocol]
    out = Path(args.out or default_out(args.policy if learned else args.segmenter, args.protocol,
                                       args.execution if learned else args.search, args.seed, scene, search_scenes,
                                       shift.label, args.env))
    from policy.run_config import RunConfig

    run_config = RunConfig(segmenter="none" if learned else args.segmenter,
                           segmenter_identity={} if learned else segmenter.identity(), protocol=args.protocol,
                           episodes_arg=n, tasks=tasks or None, max_steps=args.max_steps,
                           search="none" if learned else args.search,
                           search_config={} if learned else search.as_dict(), seed=args.seed, routing=args.routing,
                           data=str(Path(args.data).resolve()), scene=scene,
                           search_scenes=tuple(search_scenes) if search_scenes else None,
                           search_live_scene=args.search_live_scene, instructions=args.instructions,
                           shift=None if shift.clean else shift.identity(), policy=args.policy,
                           policy_identity=policy_identity, env=args.env)
    config = run_config.as_json()
    cfg_path = out / "config.json"
    if cfg_path.is_file():
        try:
            old = RunConfig.from_json(json.loads(cfg_path.read_text()))
        except ValueError as e:
            return _fail(f"{cfg_path}: {e}; give another --out")
        diff = old.differences(run_config)
        if diff:
            return _fail(f"{out} holds a run with other settings ({', '.join(diff)} differ); "
                         "give another --out or the same settings to resume it")

    try:
        ensure_data(data, args.workers)
    except ValueError as e:
        return _fail(f"--data {args.data}: {e}")
    if search_scenes:
        from sim.dataset import CalvinSplit

        have = sorted({w.scene for w in CalvinSplit(data / "training").windows if w.scene})
        bad = [x for x in search_scenes if x not in have]
        if bad:
            return _fail(f"--search-scenes: scene(s) {', '.join(bad)} not in the data set {data}; "
                         f"its training scenes: {', '.join(have)}")
    from policy.index import build_index
    from policy.protocols import episodes
    from policy.search_policy import searched_scenes
    from sim.cache import atomic_write_text

    try:
        eps = episodes(args.protocol, n, args.seed, data, _instructions(args.instructions), tasks, scene)
    except ValueError as e:
        return _fail(str(e))
    routes = _routes(eps, args.routing)
    # the tasks protocol on a few tasks indexes only the windows of the tasks its instructions route to
    needed = None
    if args.protocol == "tasks" and tasks and not learned:
        from policy.index import with_block_variants

        needed = with_block_variants(sorted({t for t in routes.values() if t != "unknown"}) or list(tasks))
    from dataclasses import replace

    from policy.run_config import data_identity, read_splits, same_data

    run_config = replace(run_config, data_identity=data_identity(data, read_splits(args.protocol, learned)))
    config = run_config.as_json()
    if cfg_path.is_file():
        stored = json.loads(cfg_path.read_text())
        same = same_data(stored, config)
        if same is None:  # written before runs recorded it: it ran on this data set
            atomic_write_text(cfg_path, json.dumps({**stored, "data_identity": config["data_identity"]}, indent=1)
                              + "\n")
        elif not same:
            return _fail(f"{out} was run on other data: the data set at {data} does not hold the frames it was "
                         "made on (data_identity differs; a data set rebuilt on another machine can differ). "
                         "Give another --out, or the --data it was made on")
    results = out / RESULT_FILE
    done = {r["id"]: r for r in read_rows(results)}
    stale = rerouted(done.values(), routes)
    if stale:
        print(f"{out}: {len(stale)} finished episodes were routed differently by the router of their time "
              f"(e.g. {stale[0]['instructions']} -> {stale[0]['routed']}); they run again, and the old rows are kept in "
              f"{STALE_FILE}", file=sys.stderr)
        drop_rows(results, out / STALE_FILE, {r["id"] for r in stale})
        done = {r["id"]: r for r in read_rows(results)}
    from policy.protocols import run_order

    ordered = sorted(eps, key=run_order(args.protocol, n))
    if args.limit is not None:
        ordered = ordered[:args.limit]
    todo = [e for e in ordered if e.id not in done]
    try:
        if learned:
            index, searched = None, policy_identity["scenes"]
        elif todo:
            # searching some of the training scenes: only their windows are segmented
            index = build_index(data, args.segmenter, tasks=needed, workers=args.workers, executor=args.executor,
                                address=args.address, scenes=search_scenes or None)
            searched = searched_scenes(index, scene, search_scenes, search_live=args.search_live_scene)
        else:  # a finished run is only re-read (its summary, its report): its index is neither built nor loaded
            index, searched = None, ()
    except ValueError as e:
        return _fail(str(e))
    out.mkdir(parents=True, exist_ok=True)
    if not cfg_path.is_file():
        atomic_write_text(cfg_path, json.dumps(config, indent=1) + "\n")
    label = f"lcbc ({args.execution})" if learned else segmenter.label()
    if learned:
        what = f"policy lcbc, weights {args.weights} (trained on scenes {', '.join(searched)})"
    elif index is not None:
        what = (f"segmenter {label}, index {index.folder.name} ({len(index)} windows, {index.rows} frames), "
                f"searching scenes {', '.join(searched)}")
    else:
        what = f"segmenter {label}, nothing left to run"
    limit = f" (this time up to the first {len(ordered)})" if args.limit is not None else ""
    print(f"{args.protocol} in scene {scene}: {len(eps)} episodes{limit}, {len(done)} already done; {what}",
          file=sys.stderr)
    from tqdm import tqdm

    video_dir = str(out / "videos") if args.videos else None
    trace_dir = str(out / "traces") if args.videos else None
    for d in filter(None, (video_dir, trace_dir)):
        Path(d).mkdir(parents=True, exist_ok=True)
    init = (str(index.folder) if index else "", args.segmenter, args.search, args.max_steps, video_dir, args.videos,
            trace_dir, args.scene, search_scenes, args.search_live_scene, None if shift.clean else shift, args.policy,
            args.weights, args.execution, args.env)
    jobs = [(e, {i: routes[i] for i in e.instructions}) for e in todo]
    old = out / "summary.json"
    wall_before = json.loads(old.read_text()).get("wall_seconds", 0.0) if old.is_file() else 0.0
    t0 = time.perf_counter()
    summarise = lambda: write_summary(out, config, done.values(), wall_before + time.perf_counter() - t0,  # noqa: E731
                                      args.workers, label, argv, planned=len(eps))
    bar = tqdm(total=len(ordered), initial=len(ordered) - len(todo), unit="ep", desc=f"{args.protocol} ({label})")
    wins = sum(bool(r["success"]) for r in done.values())
    with open(results, "a") as f:
        def handle(row):
            nonlocal wins
            append_row(f, row)
            done[row["id"]] = row
            wins += bool(row["success"])
            bar.update(1)
            bar.set_postfix(success=f"{wins}/{len(done)}")
            if len(done) % SUMMARY_EVERY == 0 and len(done) < len(eps):
                summarise()  # a partial summary, so that a long run can be looked at (and reported) as it goes

        from sim.executor import parallel_map

        for row in parallel_map(_run_one, jobs, workers=args.workers, executor=args.executor, address=args.address,
                                initializer=_init_worker, initargs=init):
            handle(row)
    bar.close()
    if todo or not _summary_holds(old, len(done)):  # a re-read of a finished run leaves its summary (wall, command) as is
        summarise()
    s = json.loads((out / "summary.json").read_text())
    lo, hi = s["success_ci95"]
    extra = f", average length {s['avg_len']:.2f}" if "avg_len" in s else ""
    print(f"{out}: success {100 * s['success_rate']:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f}) over "
          f"{s['episodes']} episodes{extra}; summary in {out / 'summary.md'}")
    return 0


def _summary_holds(path: Path, episodes: int) -> bool:
    """Whether the summary at ``path`` exists and counts ``episodes`` episodes."""
    try:
        return json.loads(path.read_text()).get("episodes") == episodes
    except (OSError, ValueError):
        return False


def write_summary(out: Path, config: dict, rows, wall_total: float, workers: int, label: str, argv=None,
                  planned: int | None = None) -> None:
    """summary.json and summary.md of the rows so far; ``wall_total`` adds up every run into this folder."""
    from policy.summary import markdown, summarize
    from sim.cache import atomic_write_text

    rows = list(rows)
    command = "python -m policy.eval " + " ".join(argv if argv is not None else sys.argv[1:])
    meta = {"env": config.get("env", "calvin-like"), "policy": config.get("policy", "search"), "segmenter": config["segmenter"], "segmenter_label": label, "protocol": config["protocol"],
            "search": config["search"], "search_config": config["search_config"], "seed": config["seed"],
            "max_steps": config["max_steps"], "routing": config["routing"], "scene": config.get("scene", "D"),
            "search_scenes": config.get("search_scenes"), "instructions": config.get("instructions", "test"),
            "shift": (config.get("shift") or {}).get("name", "clean"), "workers": workers,
            "wall_seconds": wall_total, "command": command.strip(), "planned_episodes": planned,
            "complete": planned is None or len(rows) >= planned}
    s = summarize(rows, meta)
    atomic_write_text(out / "summary.json", json.dumps(s, indent=1) + "\n")
    atomic_write_text(out / "summary.md", markdown(s))


def _test_instructions() -> dict[str, list[str]]:
    return _instructions("test")


def _instructions(which: str) -> dict[str, list[str]]:
    """The phrasings episodes draw from: ``test`` (held out; reported runs) or ``train`` (validation runs)."""
    from lang.instructions import TEST_PATH, TRAIN_PATH, load_instructions

    return load_instructions(TEST_PATH if which == "test" else TRAIN_PATH)


def _is_default_data(data: Path) -> bool:
    return data.resolve() == Path(DEFAULT_DATA).resolve()


def default_out(segmenter: str, protocol: str, search: str, seed: int, scene: str = "D", search_scenes=None,
                shift: str = "clean", env: str = "calvin-like") -> str:
    """runs/eval/<segmenter>-<protocol>-<search>-seed<seed>, with -scene<S>, -search<S...>, -shift<name> and
    -env<name> off the defaults."""
    out = f"runs/eval/{_slug(segmenter)}-{protocol}-{_slug(search)}-seed{seed}"
    if scene != "D":
        out += f"-scene{_slug(scene)}"
    if search_scenes:
        out += f"-search{''.join(search_scenes)}"
    if shift != "clean":
        out += f"-shift{_slug(Path(shift).stem if shift.endswith('.json') else shift)}"
    if env != "calvin-like":
        out += f"-env{_slug(env)}"
    return out


def _routes(eps, routing: str) -> dict[str, str]:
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


if __name__ == "__main__":
    sys.exit(main())
