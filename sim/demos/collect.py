"""python -m sim.demos.collect: generate a demonstration data set in CALVIN's layout with scripted experts.

Work is split into recordings, one per (split, scene, focus task, repetition), each with its own
seed, so the data set does not depend on the number of workers. Workers write a recording's
frames to a staging folder; the main process commits recordings in a fixed order (frames renamed
to their global ids, then the manifest and index files rewritten atomically). A rerun with the
same settings continues where a killed run stopped; nothing half-written is ever visible.

training/ holds scenes A, B, C; validation/ holds scene D, whose recordings exist only to give
evaluation protocol 1 its start states and must never reach the search data.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sim.tasks import TASKS
from sim.defaults import TRAINING_SCENES

ENVS = ("calvin-like", "calvin")
PRESETS = {
    # what the main job builds: about 15 minutes on a 2-core machine
    "default": dict(train_scenes=TRAINING_SCENES, val_scenes=("D",), per_task=2, val_per_task=10, extra_tasks=1,
                    tasks=TASKS),
    # for tests: a few tasks, one recording each
    "tiny": dict(train_scenes=("A",), val_scenes=("D",), per_task=1, val_per_task=1, extra_tasks=0,
                 tasks=("open_drawer", "turn_on_led")),
}


@dataclass(frozen=True)
class Settings:
    """Everything the data depends on (the worker count is not part of it)."""

    train_scenes: tuple[str, ...]
    val_scenes: tuple[str, ...]
    per_task: int
    val_per_task: int
    extra_tasks: int
    tasks: tuple[str, ...]
    seed: int
    depth: bool = False
    instructions: str = field(default="", compare=False)  # fingerprinted separately
    env: str = "calvin-like"  # or "calvin": recorded in calvin_env's own scenes (sim.demos.calvin_world)
    segmentation: bool = False  # also store each frame's ground-truth part ids (seg_static, seg_gripper)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["train_scenes"], d["val_scenes"], d["tasks"] = (list(self.train_scenes), list(self.val_scenes),
                                                          list(self.tasks))
        if d["env"] == "calvin-like":  # the look-alike's data sets keep the identity they had before calvin_env came
            del d["env"]
        if not d["segmentation"]:  # and every data set the one it had before --segmentation came
            del d["segmentation"]
        return d


@dataclass(frozen=True)
class Unit:
    split: str
    scene: str
    focus: str
    rep: int

    @property
    def key(self) -> str:
        return f"{self.scene}-{self.focus}-{self.rep}"


def units(settings: Settings) -> list[Unit]:
    out = []
    for split, scenes, n in (("training", settings.train_scenes, settings.per_task),
                             ("validation", settings.val_scenes, settings.val_per_task)):
        for rep in range(n):
            for scene in scenes:
                for focus in settings.tasks:
                    out.append(Unit(split, scene, focus, rep))
    return out


def _manifests(out: Path) -> dict[str, dict]:
    """The split manifests written so far at ``out`` (a build writes training's first)."""
    paths = {split: Path(out) / split / "manifest.json" for split in ("training", "validation")}
    return {split: json.loads(m.read_text()) for split, m in paths.items() if m.is_file()}


def recorded_settings(out: Path, manifests: dict[str, dict] | None = None) -> Settings | None:
    """The settings the data set at ``out`` was (or is being) built with, its instruction set as the
    digest it was fingerprinted by (None: no manifest of ours there)."""
    manifests = _manifests(out) if manifests is None else manifests
    if not manifests:
        return None
    d = dict(next(iter(manifests.values()))["settings"])
    for k in ("train_scenes", "val_scenes", "tasks"):
        d[k] = tuple(d[k])
    return Settings(**d)


def is_complete(out: Path) -> bool | None:
    """Whether the data set at ``out`` holds every recording its settings call for (None: not ours)."""
    manifests = _manifests(out)
    settings = recorded_settings(out, manifests)
    if settings is None:
        return None
    done = {split: {r["key"] for r in m["recordings"]} for split, m in manifests.items()}
    return all(u.key in done.get(u.split, ()) for u in units(settings))


def _instructions(path: Path, settings: Settings) -> tuple[dict[str, list[str]], str]:
    """The phrasings ``settings`` need from the instruction set at ``path``, and the digest that
    fingerprints them in the data set's settings."""
    import hashlib

    # extra tasks after the focus task are drawn from every task, so they need every task's phrasings
    instructions = load_instructions(Path(path), TASKS if settings.extra_tasks else settings.tasks)
    return instructions, hashlib.sha1(json.dumps(instructions, sort_keys=True).encode()).hexdigest()[:12]


def resume(out: str | os.PathLike, workers: int = 1, instructions: str | os.PathLike | None = None) -> dict:
    """Finish the interrupted build at ``out`` with the settings it was started with (its manifest's), the
    instruction set being ``instructions`` or else the project's train set. A ValueError says what is
    missing: no build there, or an instruction set that is not the one it was started with."""
    settings = recorded_settings(Path(out))
    if settings is None:
        raise ValueError(f"{out}: no data set build there to resume")
    path = Path(instructions) if instructions is not None else default_instructions_path()
    if path is None or _instructions(path, settings)[1] != settings.instructions:
        raise ValueError(f"{out} was started with an instruction set of digest {settings.instructions}, not "
                         f"{path or 'the project train set'}; resume it with python -m sim.demos.collect --out {out} "
                         "--instructions PATH (the set it was started with) and its other settings")
    settings = Settings(**{**asdict(settings), "instructions": str(path)})
    return build(out, settings, workers=workers, command=command_for(out, settings, workers))


def command_for(out, settings: Settings, workers: int) -> str:
    """A ``python -m sim.demos.collect`` command line that builds (or resumes) ``settings`` at ``out``."""
    flags = [f"--out {out}", f"--scenes {','.join(settings.train_scenes)}",
             f"--val-scenes {','.join(settings.val_scenes)}", f"--tasks {','.join(settings.tasks)}",
             f"--per-task {settings.per_task}", f"--val-per-task {settings.val_per_task}",
             f"--extra-tasks {settings.extra_tasks}", f"--seed {settings.seed}", f"--env {settings.env}",
             f"--instructions {settings.instructions}",
             f"--workers {workers}"] + (["--depth"] if settings.depth else []) \
        + (["--segmentation"] if settings.segmentation else [])
    return "python -m sim.demos.collect " + " ".join(flags)


def default_instructions_path() -> Path | None:
    """The project's train instruction set (lang/data/train.json, ``lang.instructions.TRAIN_PATH``)."""
    try:
        from lang.instructions import TRAIN_PATH
    except ImportError:
        return None
    return TRAIN_PATH if TRAIN_PATH.is_file() else None


def load_instructions(path: Path, tasks) -> dict[str, list[str]]:
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError as e:
        raise ValueError(f"instruction file {str(path)!r} does not exist") from e
    except json.JSONDecodeError as e:
        raise ValueError(f"instruction file {str(path)!r} is not valid JSON: {e}") from e
    missing = [t for t in tasks if not data.get(t)]
    if missing:
        raise ValueError(f"instruction file {str(path)!r} has no phrasings for: {', '.join(missing)}")
    return {t: list(data[t]) for t in tasks}


# ------------------------------------------------------------------------------ workers
_WORLDS: dict = {}


def _seed(settings: Settings, unit: Unit) -> np.random.SeedSequence:
    scenes = sorted(set(settings.train_scenes) | set(settings.val_scenes))
    return np.random.SeedSequence([settings.seed, scenes.index(unit.scene), TASKS.index(unit.focus), unit.rep,
                                   0 if unit.split == "training" else 1])


def _world(env: str, scene: str, segmentation: bool = False):
    """A fresh world for one recording (a used one does not step exactly like a new one)."""
    if env == "calvin":
        from sim.demos.calvin_world import CalvinWorld

        old = _WORLDS.pop(("calvin", scene), None)
        if old is not None:
            old.close()
        world = _WORLDS[("calvin", scene)] = CalvinWorld(scene, segmentation=segmentation)
        return world
    from sim.world import DeskWorld

    world = _WORLDS.get(scene)
    if world is None:
        world = _WORLDS[scene] = DeskWorld(scene)
    else:  # see DeskWorld.renew: a new client
        world.renew()
    return world


def run_unit(args) -> dict:
    """Worker: record one unit into ``staging`` and return its metadata (no images cross processes);
    with ``staging=None`` (Ray workers, which may not share this disk) the frames come back too, as
    the bytes of their files."""
    settings, unit, staging, instructions = args
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from sim.dataset import frame_arrays, frame_file_bytes, frames_digest, write_frame
    from sim.demos.play import record_session

    world = _world(settings.env, unit.scene, settings.segmentation)
    rng = np.random.default_rng(_seed(settings, unit))
    t0 = time.perf_counter()
    rec = record_session(world, rng, unit.focus, extra_tasks=settings.extra_tasks if unit.split == "training" else 0,
                         render=True, depth=settings.depth, segmentation=settings.segmentation)
    frame_bytes = None
    digest = frames_digest(frame_arrays(rec.frames, i) for i in range(len(rec.frames)))
    if staging is None:
        frame_bytes = [frame_file_bytes(frame_arrays(rec.frames, i)) for i in range(len(rec.frames))]
    else:
        staging = Path(staging)
        if staging.exists():
            shutil.rmtree(staging)
        staging.mkdir(parents=True)
        for i in range(len(rec.frames)):
            write_frame(staging / f"{i:07d}.npz", frame_arrays(rec.frames, i))
    phrasing = {w.task: instructions[w.task][int(rng.integers(len(instructions[w.task])))] for w in rec.windows}
    return {"unit": unit, "n_frames": len(rec.frames), "scene": rec.scene, "frame_bytes": frame_bytes, "digest": digest,
            "windows": [(w.task, w.start, w.end) for w in rec.windows], "attempts": rec.attempts,
            "instructions": phrasing, "seconds": time.perf_counter() - t0}


# ------------------------------------------------------------------------------ main
def _commit(writer, result: dict, staging: Path) -> None:
    from sim.dataset import frame_path
    from sim.demos.play import Window

    from sim.cache import atomic_write_bytes

    unit = result["unit"]
    start = int(writer.manifest["next_frame"])
    for i in range(result["n_frames"]):
        if result.get("frame_bytes") is not None:  # frames sent back by a Ray worker
            atomic_write_bytes(frame_path(writer.dir, start + i), result["frame_bytes"][i])
        else:
            os.replace(staging / f"{i:07d}.npz", frame_path(writer.dir, start + i))
    _add_placed(writer, unit.key, result["scene"], [Window(*w) for w in result["windows"]], result["attempts"],
                result["instructions"], result["n_frames"], result["digest"])
    shutil.rmtree(staging, ignore_errors=True)


def _add_placed(writer, key: str, scene: str, windows: list, attempts: list, instructions: dict[str, str],
                n_frames: int, digest: str | None) -> None:
    """Commit a recording whose ``n_frames`` frame files are already in place at the writer's next ids."""
    from sim.demos.play import Recording

    rec = Recording(scene=scene, windows=windows, attempts=[tuple(a) for a in attempts])
    rec.frames = [None] * n_frames
    writer.add(key, rec, instructions, frames_written=True, digest=digest)


# the settings a recording does not depend on: how many recordings per task and scene a data set holds
SIZE_FIELDS = ("per_task", "val_per_task")


def _lent(settings: Settings, source: Path) -> dict[str, dict[str, dict]]:
    """Per split, the manifest entries (by unit key) of the data set ``source``, which must have been
    made with ``settings`` but for SIZE_FIELDS (a ValueError names what differs)."""
    mine = {k: v for k, v in settings.as_dict().items() if k not in SIZE_FIELDS}
    out = {}
    for split in ("training", "validation"):
        path = Path(source) / split / "manifest.json"
        if not path.is_file():
            raise ValueError(f"--reuse {source}: no data set there ({path} is missing)")
        man = json.loads(path.read_text())
        theirs = {k: v for k, v in man["settings"].items() if k not in SIZE_FIELDS}
        if theirs != mine:
            diff = sorted(k for k in set(theirs) | set(mine) if theirs.get(k) != mine.get(k))
            hint = ""
            if "instructions" in diff:  # settings hold the instruction set's digest, not its path
                hint = (f"; its train instruction set has digest {theirs.get('instructions')}, this one "
                        f"{mine.get('instructions')}: give --instructions the set it was made with")
            raise ValueError(f"--reuse {source}: made with other settings ({', '.join(diff)} differ); only "
                             f"{' and '.join(SIZE_FIELDS)} may differ{hint}")
        out[split] = {r["key"]: r for r in man["recordings"]}
    return out


def _reuse(writers: dict, settings: Settings, source: Path, lent: dict[str, dict[str, dict]]) -> int:
    """Commit, in each split, the leading units still to do that the data set ``source`` already holds
    (``lent``, from ``_lent``): their frame files are hard-linked (copied where links fail) and their
    manifest entries re-based. A unit's recording depends on its key and the settings other than
    SIZE_FIELDS, never on the data set's size, so this gives the frames and manifests a build from
    scratch would (tested); reuse stops at a split's first unit ``source`` lacks, so the order of the
    units stays the one a build follows. Frame files are only ever replaced, never written in place,
    so shared links stay intact."""
    from sim.dataset import frame_path
    from sim.demos.play import Window

    reused = 0
    for split, writer in writers.items():
        entries = lent[split]
        for unit in (u for u in units(settings) if u.split == split):
            if unit.key in writer.done_keys:
                continue
            entry = entries.get(unit.key)
            if entry is None:
                break
            start, n = int(writer.manifest["next_frame"]), entry["end"] - entry["start"] + 1
            for i in range(n):
                src, dst = frame_path(source / split, entry["start"] + i), frame_path(writer.dir, start + i)
                dst.unlink(missing_ok=True)
                try:
                    os.link(src, dst)
                except OSError:
                    shutil.copyfile(src, dst)
            windows = [Window(t, a - entry["start"], b - entry["start"]) for t, a, b, _ in entry["windows"]]
            _add_placed(writer, unit.key, entry["scene"], windows, entry["attempts"],
                        {t: ann for t, _, _, ann in entry["windows"]}, n, entry.get("digest"))
            reused += 1
    return reused


def collect(out: Path, settings: Settings, workers: int, instructions: dict[str, list[str]], embed: bool = True,
            executor: str = "local", address: str | None = None, reuse: Path | None = None) -> dict:
    """Generate (or resume) the data set in ``out``; return a summary. ``executor``: see sim.executor.
    ``reuse``: a data set of the same settings but its size, whose recordings are taken over (``_reuse``)."""
    from tqdm import tqdm

    from sim.executor import parallel_map

    from sim.dataset import SplitWriter

    fingerprint = settings.as_dict()
    lent = _lent(settings, reuse) if reuse is not None else None  # checked before anything is written
    if out.exists() and any(out.iterdir()) and not any((out / s / "manifest.json").is_file()
                                                        for s in ("training", "validation")):
        raise ValueError(f"{out} holds something other than a data set; refusing to write there (choose another --out)")
    writers = {}
    for split in ("training", "validation"):
        writers[split] = SplitWriter(out / split, fingerprint)
        w = writers[split]
        # a killed run may leave staged recordings or frames renamed beyond the committed end
        shutil.rmtree(w.dir / ".staging", ignore_errors=True)
        nxt = int(w.manifest["next_frame"])
        for f in w.dir.glob("episode_*.npz"):
            if int(f.stem.split("_")[1]) >= nxt:
                f.unlink()
    reused = _reuse(writers, settings, reuse, lent) if reuse is not None else 0
    todo = [u for u in units(settings) if u.key not in writers[u.split].done_keys]
    total = len(units(settings))
    t0 = time.perf_counter()
    staged = executor == "local"
    jobs = [(settings, u, str(out / u.split / ".staging" / u.key) if staged else None, instructions) for u in todo]
    bar = tqdm(total=total, initial=total - len(todo), desc="recordings", unit="rec")
    frames = windows = 0

    def handle(result):
        nonlocal frames, windows
        unit = result["unit"]
        _commit(writers[unit.split], result, out / unit.split / ".staging" / unit.key)
        frames += result["n_frames"]
        windows += len(result["windows"])
        bar.update(1)
        bar.set_postfix(frames=frames, windows=windows)

    for result in parallel_map(run_unit, jobs, workers=workers, executor=executor, address=address, ordered=True):
        handle(result)
    bar.close()
    if embed:
        _embed(out, writers)
    return {"recordings": total, "new_recordings": len(todo), "new_frames": frames, "new_windows": windows,
            "reused_recordings": reused, "seconds": time.perf_counter() - t0}


def _embed(out: Path, writers) -> None:
    """language/emb with lang's default sentence encoder (MiniLM, 384-d like CALVIN's), when installed."""
    try:
        from lang.encoders import EncoderError, load_encoder
    except ImportError:
        print("lang's encoders cannot be imported: language/emb left out", file=sys.stderr)
        return
    from sim.dataset import add_embeddings

    try:
        encoder = load_encoder("minilm")
    except (EncoderError, ImportError) as e:
        print(f"no sentence encoder ({e}): language/emb left out", file=sys.stderr)
        return
    for w in writers.values():
        add_embeddings(w.dir, lambda texts: encoder.encode(texts) if texts else np.zeros((0, 384)))


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m sim.demos.collect", description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="data-set folder (created; a rerun resumes it)")
    ap.add_argument("--preset", default="default", help=f"one of: {', '.join(PRESETS)} (default: default)")
    ap.add_argument("--scenes", help="training scenes, comma-separated (default: the preset's, A,B,C)")
    ap.add_argument("--val-scenes", help="validation scenes (default: the preset's, D)")
    ap.add_argument("--tasks", help="comma-separated task names (default: the preset's)")
    ap.add_argument("--per-task", type=int, help="training recordings per task and scene")
    ap.add_argument("--val-per-task", type=int, help="validation recordings per task and scene")
    ap.add_argument("--extra-tasks", type=int, help="random tasks after the focus task in a training recording")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--executor", default="local", help="local (processes on this machine) or ray")
    ap.add_argument("--address", help="Ray cluster address (with --executor ray; default: start a local Ray)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--depth", action="store_true", help="also store depth images")
    ap.add_argument("--segmentation", action="store_true", help="also store each frame's ground-truth part ids "
                    "(seg_static, seg_gripper): the oracle's mask index reads them instead of rendering every frame "
                    "again (CALVIN's own data has none; extra keys in CALVIN's layout, which its readers skip)")
    ap.add_argument("--env", default="calvin-like",
                    help="calvin-like (our look-alike, default) or calvin (calvin_env's "
                    "own scenes A-D, optional: see sim.calvin; CALVIN's camera sizes and scene names)")
    ap.add_argument("--instructions",
                    help="train instruction set (JSON task -> phrasings; default: lang/data/train.json)")
    ap.add_argument("--no-embed", action="store_true", help="do not compute language/emb")
    ap.add_argument("--reuse", help="a data set made with the same settings but --per-task / --val-per-task: the "
                    "recordings it holds are linked in, not recorded again (the result equals a build from scratch)")
    return ap


def parse_args(argv=None) -> tuple[argparse.Namespace, Settings]:
    from sim.scene_spec import load_scene

    ap = parser()
    args = ap.parse_args(argv)
    if args.preset not in PRESETS:
        ap.error(f"unknown preset {args.preset!r}; choose one of: {', '.join(PRESETS)}")
    p = dict(PRESETS[args.preset])
    for name, key in (("scenes", "train_scenes"), ("val_scenes", "val_scenes"), ("tasks", "tasks")):
        value = getattr(args, name)
        if value is not None:
            p[key] = tuple(s.strip() for s in value.split(",") if s.strip())
    for key in ("per_task", "val_per_task", "extra_tasks"):
        if getattr(args, key) is not None:
            p[key] = getattr(args, key)
            if p[key] < 0:
                ap.error(f"--{key.replace('_', '-')} must be >= 0, got {p[key]}")
    for t in p["tasks"]:
        if t not in TASKS:
            ap.error(f"unknown task {t!r}; choose from: {', '.join(TASKS)}")
    if args.env not in ENVS:
        ap.error(f"--env {args.env!r}: choose one of {', '.join(ENVS)}")
    if args.env == "calvin":
        from sim.calvin import calvin_missing

        if calvin_missing():
            ap.error(f"--env calvin: {calvin_missing()}")
    for s in (*p["train_scenes"], *p["val_scenes"]):
        try:
            if args.env == "calvin":
                from sim.calvin import check_scene

                check_scene(s)
            else:
                load_scene(s)
        except (ValueError, FileNotFoundError) as e:
            ap.error(str(e))
    if set(p["train_scenes"]) & set(p["val_scenes"]):
        ap.error(f"scene(s) {sorted(set(p['train_scenes']) & set(p['val_scenes']))} in both training and validation: "
                 "the held-out scene must stay out of the training split")
    if args.workers < 1:
        ap.error(f"--workers must be >= 1, got {args.workers}")
    from sim.executor import check_executor

    try:
        check_executor(args.executor, args.address)
    except ValueError as e:
        ap.error(str(e))
    path = Path(args.instructions) if args.instructions else default_instructions_path()
    if path is None:
        ap.error("no instruction set found (lang/data/train.json); give --instructions PATH")
    settings = Settings(seed=args.seed, depth=args.depth, segmentation=args.segmentation, instructions=str(path),
                        env=args.env, **p)
    return args, settings


def _write_summary(out: Path, summary: dict, workers: int, command: str) -> None:
    """out/summary.json: totals over every run that built this data set (generation time adds up)."""
    from sim.cache import atomic_write_text

    path = out / "summary.json"
    old = json.loads(path.read_text()) if path.is_file() else {"seconds": 0.0}
    frames = windows = 0
    for man in _manifests(out).values():
        frames += int(man["next_frame"])
        windows += sum(len(r["windows"]) for r in man["recordings"])
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    atomic_write_text(path, json.dumps({"command": command.strip(), "workers": workers, "frames": frames,
                                        "windows": windows, "bytes": size,
                                        "seconds": old["seconds"] + summary["seconds"]}, indent=1) + "\n")


def build(out: str | os.PathLike, settings: Settings, *, workers: int = 1, embed: bool = True, executor: str = "local",
          address: str | None = None, command: str | None = None, reuse: str | os.PathLike | None = None) -> dict:
    """Generate (or resume) the data set ``settings`` describe at ``out`` and write its summary.json;
    ``settings.instructions`` is the path of the train instruction set. What ``python -m sim.demos.collect``
    runs; ``policy.eval`` calls it to build the default data set. A ValueError names bad input."""
    instructions, digest = _instructions(Path(settings.instructions), settings)
    settings = Settings(**{**asdict(settings), "instructions": digest})
    out = Path(out)
    if reuse is not None and Path(reuse).resolve() == out.resolve():
        raise ValueError(f"--reuse {reuse} is the --out folder itself")
    summary = collect(out, settings, workers, instructions, embed=embed, executor=executor, address=address,
                      reuse=Path(reuse) if reuse is not None else None)
    _write_summary(out, summary, workers, command or f"python -m sim.demos.collect --out {out} --workers {workers}")
    return summary


def default_settings(preset: str = "default") -> Settings:
    """The settings of a preset with the default train instruction set (lang/data/train.json)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of: {', '.join(PRESETS)}")
    path = default_instructions_path()
    if path is None:
        raise ValueError("no instruction set found (lang/data/train.json); "
                         "run python -m sim.demos.collect --instructions PATH")
    return Settings(seed=0, instructions=str(path), **PRESETS[preset])


def main(argv=None) -> int:
    args, settings = parse_args(argv)
    command = "python -m sim.demos.collect " + " ".join(argv if argv is not None else sys.argv[1:])
    try:
        summary = build(args.out, settings, workers=args.workers, embed=not args.no_embed, executor=args.executor,
                        address=args.address, command=command, reuse=args.reuse)
    except ValueError as e:
        parser().error(str(e))
    reused = f", {summary['reused_recordings']} linked from {args.reuse}" if args.reuse else ""
    print(f"{args.out}: {summary['new_recordings']} new recordings of {summary['recordings']}{reused} "
          f"({summary['new_frames']} frames, {summary['new_windows']} windows) in {summary['seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
