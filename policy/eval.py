"""python -m policy.eval: evaluate the search policy with a segmenter on one protocol in scene D.

    python -m policy.eval --segmenter hsv                       # protocol tasks, 34 x 10 rollouts
    python -m policy.eval --segmenter hsv --protocol chains --episodes 100 --workers 2
    python -m policy.eval --segmenter hsv --protocol chains --executor ray --address auto --workers 64

A run folder (``--out``, default runs/eval/<segmenter>-<protocol>-<search>-seed<seed>) receives
config.json, episodes.jsonl (one line per finished episode, appended as episodes end), and at the
end summary.json and summary.md. A rerun with the same settings continues: finished episodes are
kept, a half-written last line is dropped, nothing is duplicated. Finished episodes whose
instructions the router now routes otherwise (it was refitted since) are run again; their old
rows move to episodes.rerouted.jsonl. When the data set (``--data``)
does not exist, the default one is built first (``python -m sim.collect``).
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
RESULT_FILE = "episodes.jsonl"
STALE_FILE = "episodes.rerouted.jsonl"  # rows set aside because the router now routes them otherwise
SUMMARY_EVERY = 20  # episodes between partial summaries

_worker: dict[str, Any] = {}


# ----------------------------------------------------------------------------------------- workers
def _init_worker(index_folder: str, spec: str, search: str, max_steps: int, video_dir: str | None,
                 videos: int, trace_dir: str | None) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from policy.config import parse_search
    from policy.index import MaskIndex
    from policy.search_policy import SearchPolicy
    from segmenters.registry import from_spec
    from sim.env import CalvinLikeEnv

    segmenter = from_spec(spec)
    needs_seg = "seg" in segmenter.requirements.inputs
    _worker.update(
        env=CalvinLikeEnv("D", action_mode="mixed", segmentation=needs_seg),
        policy=SearchPolicy(MaskIndex(index_folder), segmenter, parse_search(search)),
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
def parse_args(argv=None) -> argparse.Namespace:
    from policy.protocols import DEFAULT_EPISODES, PROTOCOLS

    ap = argparse.ArgumentParser(prog="python -m policy.eval", description=__doc__.splitlines()[0])
    ap.add_argument("--segmenter", default="hsv", help="segmenter name or spec, e.g. hsv, oracle, hsv:positional=false")
    ap.add_argument("--protocol", default="tasks", help=f"one of: {', '.join(PROTOCOLS)} (default: tasks)")
    ap.add_argument("--episodes", type=int, help="rollouts per task (tasks) or episodes (neutral, chains); default: "
                    + ", ".join(f"{k} {v}" for k, v in DEFAULT_EPISODES.items()))
    ap.add_argument("--tasks", help="tasks protocol only: comma-separated subset of tasks")
    ap.add_argument("--max-steps", type=int, default=360, help="steps per subtask (default 360)")
    ap.add_argument("--search", default="paper", help="search preset paper|full, with options: full:alpha=0.99")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--executor", default="local", help="local (processes on this machine, default) or ray")
    ap.add_argument("--address", help="Ray cluster address, e.g. auto (with --executor ray; default: a local Ray)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=DEFAULT_DATA, help=f"data-set folder (default {DEFAULT_DATA}; built if missing)")
    ap.add_argument("--out", help="run folder (default runs/eval/<segmenter>-<protocol>-<search>-seed<seed>)")
    ap.add_argument("--videos", type=int, default=0, help="save rollout GIFs and traces of the first K episodes")
    ap.add_argument("--routing", default="router", choices=("router", "task"),
                    help="router: instructions go through lang's router (default); task: the true task name "
                    "(as the authors' code)")
    return ap.parse_args(argv)


def _slug(spec: str) -> str:
    """A spec such as ``full:alpha=0.99`` as a folder-name part (``full_alpha-0.99``)."""
    return spec.replace(":", "_").replace(",", "_").replace("=", "-").replace("/", "-")


def _fail(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


def ensure_data(data: Path, workers: int) -> None:
    """Build (or finish) the default data set at ``data`` unless a complete one is there: ours with
    every recording its settings call for, or a real CALVIN folder. A killed build is resumed."""
    from sim import collect

    status = collect.is_complete(data)
    calvin = (data / "training" / "lang_annotations" / "auto_lang_ann.npy").is_file()
    if status or (status is None and calvin):
        return
    what = "finishing the interrupted data set" if status is False else "no data set there: building the default one"
    print(f"{data}: {what} first (python -m sim.collect --out {data}); it resumes if interrupted.", file=sys.stderr)
    rc = collect.main(["--out", str(data), "--workers", str(workers)])
    if rc != 0:
        raise SystemExit(rc)


def main(argv=None) -> int:
    args = parse_args(argv)
    from policy.config import parse_search
    from policy.protocols import DEFAULT_EPISODES, check_protocol

    try:
        check_protocol(args.protocol)
        from segmenters.registry import from_spec

        segmenter = from_spec(args.segmenter)
        search = parse_search(args.search)
        from sim.executor import check_executor

        check_executor(args.executor, args.address)
    except ValueError as e:
        return _fail(str(e))
    for name in ("max_steps", "workers"):
        if getattr(args, name) < 1:
            return _fail(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.episodes is not None and args.episodes < 1:
        return _fail(f"--episodes must be >= 1, got {args.episodes}")
    if args.videos < 0:
        return _fail(f"--videos must be >= 0, got {args.videos}")
    tasks = None
    if args.tasks:
        from sim.tasks import TASKS

        if args.protocol != "tasks":
            return _fail("--tasks applies to --protocol tasks only")
        tasks = tuple(t.strip() for t in args.tasks.split(",") if t.strip())
        bad = [t for t in tasks if t not in TASKS]
        if bad:
            return _fail(f"unknown task(s) {bad}; choose from: {', '.join(TASKS)}")
    n = args.episodes or DEFAULT_EPISODES[args.protocol]
    out = Path(args.out or f"runs/eval/{_slug(args.segmenter)}-{args.protocol}-{_slug(args.search)}-seed{args.seed}")
    config = {"segmenter": args.segmenter, "segmenter_identity": segmenter.identity(), "protocol": args.protocol,
              "episodes_arg": n, "tasks": list(tasks) if tasks else None, "max_steps": args.max_steps,
              "search": args.search, "search_config": search.as_dict(), "seed": args.seed, "routing": args.routing,
              "data": str(Path(args.data).resolve())}
    cfg_path = out / "config.json"
    if cfg_path.is_file():
        old = json.loads(cfg_path.read_text())
        if isinstance(old.get("search_config"), dict):  # options added since: their defaults are the old behaviour
            from policy.config import SearchConfig

            old["search_config"] = {**SearchConfig().as_dict(), **old["search_config"]}
        diff = sorted(k for k in set(old) | set(config) if old.get(k) != json.loads(json.dumps(config)).get(k))
        if diff:
            return _fail(f"{out} holds a run with other settings ({', '.join(diff)} differ); "
                         "give another --out or the same settings to resume it")

    data = Path(args.data)
    ensure_data(data, args.workers)
    from policy.index import build_index
    from policy.protocols import episodes
    from sim.cache import atomic_write_text

    index = build_index(data, args.segmenter, workers=args.workers)
    test_set = _test_instructions()
    eps = episodes(args.protocol, n, args.seed, data, test_set, tasks)
    routes = _routes(eps, args.routing)
    out.mkdir(parents=True, exist_ok=True)
    if not cfg_path.is_file():
        atomic_write_text(cfg_path, json.dumps(config, indent=1) + "\n")
    results = out / RESULT_FILE
    done = {r["id"]: r for r in read_rows(results)}
    stale = rerouted(done.values(), routes)
    if stale:
        print(f"{out}: {len(stale)} finished episodes were routed differently by the router of their time "
              f"(e.g. {stale[0]['instructions']} -> {stale[0]['routed']}); they run again, and the old rows are kept in "
              f"{STALE_FILE}", file=sys.stderr)
        drop_rows(results, out / STALE_FILE, {r["id"] for r in stale})
        done = {r["id"]: r for r in read_rows(results)}
    todo = [e for e in eps if e.id not in done]
    print(f"{args.protocol}: {len(eps)} episodes, {len(done)} already done; segmenter {segmenter.label()}, "
          f"index {index.folder.name} ({len(index)} windows, {index.rows} frames)", file=sys.stderr)
    from tqdm import tqdm

    video_dir = str(out / "videos") if args.videos else None
    trace_dir = str(out / "traces") if args.videos else None
    for d in filter(None, (video_dir, trace_dir)):
        Path(d).mkdir(parents=True, exist_ok=True)
    init = (str(index.folder), args.segmenter, args.search, args.max_steps, video_dir, args.videos, trace_dir)
    jobs = [(e, {i: routes[i] for i in e.instructions}) for e in todo]
    old = out / "summary.json"
    wall_before = json.loads(old.read_text()).get("wall_seconds", 0.0) if old.is_file() else 0.0
    t0 = time.perf_counter()
    summarise = lambda: write_summary(out, config, done.values(), wall_before + time.perf_counter() - t0,  # noqa: E731
                                      args.workers, segmenter.label(), argv, planned=len(eps))
    bar = tqdm(total=len(eps), initial=len(done), unit="ep", desc=f"{args.protocol} ({segmenter.label()})")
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
    summarise()
    s = json.loads((out / "summary.json").read_text())
    lo, hi = s["success_ci95"]
    extra = f", average length {s['avg_len']:.2f}" if "avg_len" in s else ""
    print(f"{out}: success {100 * s['success_rate']:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f}) over "
          f"{s['episodes']} episodes{extra}; summary in {out / 'summary.md'}")
    return 0


def write_summary(out: Path, config: dict, rows, wall_total: float, workers: int, label: str, argv=None,
                  planned: int | None = None) -> None:
    """summary.json and summary.md of the rows so far; ``wall_total`` adds up every run into this folder."""
    from policy.summary import markdown, summarize
    from sim.cache import atomic_write_text

    rows = list(rows)
    command = "python -m policy.eval " + " ".join(argv if argv is not None else sys.argv[1:])
    meta = {"segmenter": config["segmenter"], "segmenter_label": label, "protocol": config["protocol"],
            "search": config["search"], "search_config": config["search_config"], "seed": config["seed"],
            "max_steps": config["max_steps"], "routing": config["routing"], "scene": "D", "workers": workers,
            "wall_seconds": wall_total, "command": command.strip(), "planned_episodes": planned,
            "complete": planned is None or len(rows) >= planned}
    s = summarize(rows, meta)
    atomic_write_text(out / "summary.json", json.dumps(s, indent=1) + "\n")
    atomic_write_text(out / "summary.md", markdown(s))


def _test_instructions() -> dict[str, list[str]]:
    from lang.instructions import TEST_PATH, load_instructions

    return load_instructions(TEST_PATH)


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
