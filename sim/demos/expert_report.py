"""python -m sim.demos.expert_report: how good are the scripted experts, and do their recordings replay?

For every scene and task it runs focus recordings (as sim.demos.collect does, without images) until
each task has been attempted at least --attempts times, then replays every successful window's
recorded actions (relative and absolute) from its first frame and asks the oracle again. Results
stream to a JSONL file (resumable: a rerun skips finished recordings) and end in a Markdown report
with a figure and a JSON file of the same numbers (``<out>.json``); with --dataset it also reports
that data set's size and generation time.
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

from sim.tasks import TASKS

GOAL_SUCCESS = 0.95
GOAL_REPLAY = 0.99
GOALS = {"calvin-like": GOAL_SUCCESS, "calvin": 0.90}  # calvin_env's experts: the goal its issue sets


ENVS = ("calvin-like", "calvin")


def make_world(scene: str, env: str = "calvin-like"):
    """Our look-alike's world, or with ``env="calvin"`` calvin_env's (sim.demos.calvin_world)."""
    if env == "calvin":
        from sim.demos.calvin_world import CalvinWorld

        return CalvinWorld(scene)
    from sim.world import DeskWorld

    return DeskWorld(scene)


def run_one(scene: str, focus: str, rep: int, seed: int, world=None, env: str = "calvin-like") -> dict:
    from sim.demos.play import record_session
    from sim.demos.replay import replay_recording_window

    world = world or make_world(scene, env)
    rng = np.random.default_rng(np.random.SeedSequence([seed, ord(scene[0]), TASKS.index(focus), rep, 7]))
    t0 = time.perf_counter()
    rec = record_session(world, rng, focus, extra_tasks=0, render=False)
    seconds = time.perf_counter() - t0
    windows = []
    for w in rec.windows:
        rel = replay_recording_window(world, rec, w, "relative")[0]
        ab = replay_recording_window(world, rec, w, "absolute")[0]
        windows.append({"task": w.task, "length": w.end - w.start + 1, "replay_relative": rel, "replay_absolute": ab})
    return {"key": f"{scene}-{focus}-{rep}", "scene": scene, "focus": focus, "rep": rep, "seconds": seconds,
            "attempts": [list(a) for a in rec.attempts], "windows": windows}


def _worker(args):
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    scene, jobs, seed, env = args
    world = make_world(scene, env)
    try:
        return [run_one(scene, focus, rep, seed, world) for focus, rep in jobs]
    finally:
        if env == "calvin":
            world.close()


def load_rows(path: Path) -> list[dict]:
    rows = []
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:  # a line cut by a kill: dropped, and redone
                pass
    return rows


def summarise(rows: list[dict], scenes: list[str]) -> dict:
    att = defaultdict(lambda: [0, 0])
    lens = defaultdict(list)
    replay = defaultdict(lambda: [0, 0, 0])
    reasons = defaultdict(lambda: defaultdict(int))
    dead_ends = defaultdict(int)
    for r in rows:
        for task, ok, why in r["attempts"]:
            if why.startswith(("no start state", "infeasible after")):
                # never tried: no start state was drawn for it, or its lead-in (a lift) left a state
                # the focus cannot be done from (e.g. both shelf compartments taken)
                dead_ends[(task, r["scene"])] += 1
                continue
            att[(task, r["scene"])][0] += int(ok)
            att[(task, r["scene"])][1] += 1
            if not ok:
                reasons[(task, r["scene"])][why] += 1
        for w in r["windows"]:
            lens[(w["task"], r["scene"])].append(w["length"])
            replay[w["task"]][0] += int(w["replay_relative"])
            replay[w["task"]][1] += int(w["replay_absolute"])
            replay[w["task"]][2] += 1
    return {"attempts": att, "lengths": lens, "replay": replay, "reasons": reasons, "scenes": scenes,
            "dead_ends": dead_ends}


def report(s: dict, command: str, dataset: Path | None, seconds: float, timed: Path | None = None,
           env: str = "calvin-like", figure_name: str = "experts_replay.png") -> str:
    scenes = s["scenes"]
    title = ("# Scripted experts" if env == "calvin-like"
             else "# Scripted experts in calvin_env (CALVIN's own simulator)")
    judge = "our oracle (sim.oracle)" if env == "calvin-like" else "CALVIN's own task oracle (calvin_env's Tasks)"
    goal = GOALS[env]
    lines = [title, "", f"Command: `{command}`", "", f"Judge: {judge}.", "",
             "Each cell: successes / attempts of the task's expert "
             "(attempted as the focus of a recording or as a lead-in "
             "to one, e.g. a lift before a place), over seeded random start states. Goal: at least "
             f"{goal:.0%} in every cell. Lengths are the annotated windows' frames (median / max).", "",
             "| task | " + " | ".join(scenes) + " | length (median / max) |", "|---|" + "---|" * len(scenes) + "---|"]
    below = []
    for t in TASKS:
        cells = []
        for sc in scenes:
            ok, n = s["attempts"].get((t, sc), [0, 0])
            cells.append(f"{ok}/{n}" + (" **" + f"{ok / n:.0%}" + "**" if n and ok / n < goal else ""))
            if n and ok / n < goal:
                why = ", ".join(f"{k} x{v}" for k, v in s["reasons"][(t, sc)].items())
                below.append(f"- {t} in {sc}: {ok}/{n} ({why})")
        allens = [x for sc in scenes for x in s["lengths"].get((t, sc), [])]
        ln = f"{int(np.median(allens))} / {max(allens)}" if allens else "-"
        lines.append(f"| {t} | " + " | ".join(cells) + f" | {ln} |")
    total_ok = sum(v[0] for v in s["attempts"].values())
    total_n = sum(v[1] for v in s["attempts"].values())
    lines += ["", f"All attempts: {total_ok}/{total_n} ({total_ok / max(total_n, 1):.1%}).", ""]
    lines += (["Below the goal:", *below, ""] if below else ["Every task meets the goal in every scene.", ""])
    if s["dead_ends"]:
        lines += ["Recordings whose focus was never attempted (not counted above): "
                  + ", ".join(f"{t} in {sc} x{n}" for (t, sc), n in sorted(s["dead_ends"].items())) + ".", ""]
    rel = sum(v[0] for v in s["replay"].values())
    ab = sum(v[1] for v in s["replay"].values())
    n = sum(v[2] for v in s["replay"].values())
    lines += ["## Replay consistency", "",
              "Every successful window replayed from its recorded first frame with its recorded actions "
              "(`rel_actions` in relative mode, `actions` in absolute mode), judged by the oracle again "
              f"(30 extra steps of holding still allowed). Goal: at least {GOAL_REPLAY:.0%}.", "",
              f"- relative: {rel}/{n} ({rel / max(n, 1):.1%})", f"- absolute: {ab}/{n} ({ab / max(n, 1):.1%})", "",
              f"![replay consistency per task]({figure_name})", ""]
    if env == "calvin":
        lines += ["## What the experts read from calvin_env's meshes", "",
                  "Each scene's static view (the door at its left end, the drawer half out) with the features "
                  "sim.demos.calvin_world.CalvinGeometry probed in the loaded collision shapes: the drawer's bar, "
                  "the door's knob, the button, the switch's bar, and in red the band of the shelf where a hand "
                  "pointing down fits beside the door.", "",
                  f"![the probed geometry]({figure_name.replace('_replay', '_geometry')})", ""]
    if dataset is not None:
        summ = dataset / "summary.json"
        if summ.is_file():
            d = json.loads(summ.read_text())
            lines += ["## The default data set", "",
                      f"`{d['command']}`: {d['frames']} frames, {d['windows']} annotated windows, "
                      f"{d['bytes'] / 1e9:.2f} GB on disk, generated in {d['seconds'] / 60:.1f} minutes "
                      f"with {d['workers']} workers on this machine.", ""]
    if timed is not None:
        d = json.loads(Path(timed).read_text())
        lines += [f"Generation time of the default preset, a fresh build timed on a quiet machine: "
                  f"**{d['seconds'] / 60:.1f} minutes** with {d['workers']} workers (`{d['command']}`; "
                  f"{d['frames']} frames; goal: 20 minutes).", ""]
    lines += [f"Recording time of these runs (physics only, no images): {seconds / 60:.1f} minutes.", ""]
    return "\n".join(lines)


def figure(s: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = [t for t in TASKS if s["replay"].get(t, [0, 0, 0])[2]]
    rel = [s["replay"][t][0] / s["replay"][t][2] for t in tasks]
    ab = [s["replay"][t][1] / s["replay"][t][2] for t in tasks]
    fig, ax = plt.subplots(figsize=(11, 4.2))
    x = np.arange(len(tasks))
    ax.bar(x - 0.2, rel, 0.4, label="relative (rel_actions)")
    ax.bar(x + 0.2, ab, 0.4, label="absolute (actions)")
    ax.axhline(GOAL_REPLAY, color="k", ls="--", lw=0.8, label=f"goal {GOAL_REPLAY:.0%}")
    ax.set_xticks(x, tasks, rotation=75, fontsize=7)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("replayed windows judged successful")
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def project(camera, points) -> np.ndarray:
    """Pixel (x, y) of world points in a calvin_env static camera (its pybullet view and projection)."""
    view = np.asarray(camera.viewMatrix, float).reshape(4, 4).T
    proj = np.asarray(camera.projectionMatrix, float).reshape(4, 4).T
    pts = np.c_[np.asarray(points, float), np.ones(len(points))]
    clip = (proj @ view @ pts.T).T
    ndc = clip[:, :3] / clip[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) / 2 * camera.width, (1 - ndc[:, 1]) / 2 * camera.height]


def geometry_figure(scenes: list[str], path: Path, scale: int = 3) -> None:
    """Each calvin_env scene's static view with what the experts read from its meshes drawn on it: the
    drawer's bar, the door's knob, the button, the switch's bar and the shelf's band where a hand fits."""
    import cv2

    from sim.demos.calvin_world import CalvinWorld, hand_band

    tiles = []
    for scene in scenes:
        world = CalvinWorld(scene)
        try:
            g = world.geometry
            obs = g._probe_obs(None)
            obs[0] = g.limits["slider"][1]  # the door at its left end, the drawer half out
            obs[1] = 0.5 * g.limits["drawer"][1]
            world.set_state(None, obs)
            img = cv2.resize(world.render_static()["rgb"], None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
            cam = world.e.cameras[0]
            marks = {"drawer bar": g.drawer_bar(obs[1]), "door knob": g.door_knob(obs[0]), "button": g.button,
                     "switch bar": g.switch_bar}
            colours = {"drawer bar": (255, 200, 0), "door knob": (0, 255, 255), "button": (255, 0, 255),
                       "switch bar": (0, 255, 0)}
            for name, box in marks.items():
                corners = np.array([[x, y, z] for x in (box.lo[0], box.hi[0]) for y in (box.lo[1], box.hi[1])
                                    for z in (box.lo[2], box.hi[2])])
                px = project(cam, corners) * scale
                (x0, y0), (x1, y1) = px.min(0).astype(int), px.max(0).astype(int)
                cv2.rectangle(img, (x0, y0), (x1, y1), colours[name], 2)
                cv2.putText(img, name, (x0, max(y0 - 4, 10)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colours[name], 1)
            for side in ("slider_left", "slider_right"):
                b = g.surfaces[side]
                lo, hi = hand_band(g, obs[0], float(b.lo[0]), float(b.hi[0]))
                if lo <= hi:
                    y = float(b.centre[1])
                    px = (project(cam, [[lo, y, g.shelf_z], [hi, y, g.shelf_z]]) * scale).astype(int)
                    cv2.line(img, tuple(px[0]), tuple(px[1]), (255, 64, 64), 3)
            cv2.putText(img, f"calvin_env {scene}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2)
            tiles.append(img)
        finally:
            world.close()
    import imageio.v2 as imageio

    imageio.imwrite(path, np.concatenate(tiles, axis=1))


NOTES = "<!-- notes below this line are kept when sim.demos.expert_report rewrites the file -->"


def as_json(s: dict, command: str, dataset: Path | None, seconds: float, timed: Path | None = None,
            env: str = "calvin-like") -> dict:
    """Everything the report prints, as plain JSON: per task and scene the successes, attempts and
    failure reasons, window lengths, replay counts, dead ends, the data set and the timed build."""
    cells = {}
    for (task, scene), (ok, n) in sorted(s["attempts"].items()):
        cells.setdefault(task, {})[scene] = {"successes": ok, "attempts": n,
                                             "reasons": dict(s["reasons"].get((task, scene), {}))}
    lengths = {}
    for (task, scene), ls in sorted(s["lengths"].items()):
        lengths.setdefault(task, {})[scene] = {"n": len(ls), "median": float(np.median(ls)), "max": int(max(ls))}
    out = {"command": command, "env": env, "scenes": list(s["scenes"]), "goal_success": GOALS[env],
           "goal_replay": GOAL_REPLAY, "cells": cells, "window_lengths": lengths,
           "replay": {t: {"relative": v[0], "absolute": v[1], "windows": v[2]} for t, v in sorted(s["replay"].items())},
           "dead_ends": [{"task": t, "scene": sc, "recordings": n} for (t, sc), n in sorted(s["dead_ends"].items())],
           "recording_seconds": seconds}
    if dataset is not None and (dataset / "summary.json").is_file():
        out["dataset"] = json.loads((dataset / "summary.json").read_text())
    if timed is not None:
        out["timed_build"] = json.loads(Path(timed).read_text())
    return out


def main(argv=None) -> int:
    from sim.scene_spec import load_scene

    ap = argparse.ArgumentParser(prog="python -m sim.demos.expert_report", description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="A,B,C,D")
    ap.add_argument("--env", default="calvin-like", help="calvin-like (our look-alike, default) or calvin (calvin_env, "
                    "optional: its scenes A-D; writes results/calvin_experts.md unless --out says otherwise)")
    ap.add_argument("--attempts", type=int, default=20, help="focus recordings per task and scene (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--work", help="folder for the resumable JSONL of results (default runs/expert_report[_calvin])")
    ap.add_argument("--out",
                    help="the report (default results/experts.md; with --env calvin results/calvin_experts.md)")
    ap.add_argument("--dataset", help="a data set made by sim.demos.collect, to report its size and generation time")
    ap.add_argument("--timed", help="summary.json of a build of the default preset timed on a quiet machine")
    args = ap.parse_args(argv)
    if args.timed:  # checked before any work, so a typo costs nothing
        try:
            d = json.loads(Path(args.timed).read_text())
            missing = [k for k in ("seconds", "workers", "command", "frames") if k not in d]
        except (OSError, ValueError) as e:
            ap.error(f"--timed {args.timed!r}: not a readable summary.json of sim.demos.collect ({e})")
        if missing:
            ap.error(f"--timed {args.timed!r}: a summary.json of sim.demos.collect has {', '.join(missing)}; "
                     "this one has not")
    if args.env not in ENVS:
        ap.error(f"--env {args.env!r}: choose one of {', '.join(ENVS)}")
    scenes = [s.strip() for s in args.scenes.split(",") if s.strip()]
    calvin = args.env == "calvin"
    if calvin:
        from sim.calvin import calvin_missing, check_scene

        if calvin_missing():
            ap.error(f"--env calvin: {calvin_missing()}")
    for sc in scenes:
        try:
            check_scene(sc) if calvin else load_scene(sc)
        except (ValueError, FileNotFoundError) as e:
            ap.error(str(e))
    args.work = args.work or ("runs/expert_report_calvin" if calvin else "runs/expert_report")
    args.out = args.out or ("results/calvin_experts.md" if calvin else "results/experts.md")
    if args.attempts < 1:
        ap.error(f"--attempts must be >= 1, got {args.attempts}")
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    rows_path = work / f"rows_seed{args.seed}.jsonl"
    rows = load_rows(rows_path)
    done = {r["key"] for r in rows}
    t0 = time.perf_counter()
    from tqdm import tqdm

    todo = [(sc, focus, rep) for rep in range(args.attempts) for sc in scenes for focus in TASKS
            if f"{sc}-{focus}-{rep}" not in done]
    # batches of one scene each (a worker builds its world once per batch), repetition by
    # repetition, so that a partial run still covers every task and scene
    batches = []
    for rep in range(args.attempts):
        for sc in scenes:
            jobs = [(f, r) for s_, f, r in todo if s_ == sc and r == rep]
            for i in range(0, len(jobs), 17):
                batches.append((sc, jobs[i:i + 17], args.seed, args.env))
    bar = tqdm(total=len(todo), desc="expert recordings", unit="rec")
    with open(rows_path, "a") as fh:
        def write(batch_rows):
            for row in batch_rows:
                fh.write(json.dumps(row) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
            rows.extend(batch_rows)
            bar.update(len(batch_rows))

        if args.workers <= 1:
            for b in batches:
                write(_worker(b))
        else:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(args.workers) as pool:
                for batch_rows in pool.imap_unordered(_worker, batches):
                    write(batch_rows)
    bar.close()
    s = summarise(rows, scenes)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure_name = f"{out.stem}_replay.png"
    figure(s, out.with_name(figure_name))
    if calvin:
        geometry_figure(scenes, out.with_name(f"{out.stem}_geometry.png"))
    total_seconds = sum(r["seconds"] for r in rows)
    command = "python -m sim.demos.expert_report " + " ".join(argv if argv is not None else sys.argv[1:])
    from sim.cache import atomic_write_text

    text = report(s, command.strip(), Path(args.dataset) if args.dataset else None, total_seconds,
                  Path(args.timed) if args.timed else None, env=args.env, figure_name=figure_name)
    if out.is_file() and NOTES in out.read_text():  # hand-written notes below the marker are kept
        text = text.rstrip() + "\n\n" + NOTES + out.read_text().split(NOTES, 1)[1]
    payload = as_json(s, command.strip(), Path(args.dataset) if args.dataset else None, total_seconds,
                      Path(args.timed) if args.timed else None, env=args.env)
    atomic_write_text(out.with_suffix(".json"), json.dumps(payload, indent=1) + "\n")
    atomic_write_text(out, text)
    print(f"wrote {out} ({len(rows)} recordings; {time.perf_counter() - t0:.0f} s this run)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
