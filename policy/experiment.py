"""python -m policy.experiment: experiments as files. A TOML file declares a report's runs and the reports.

    python -m policy.experiment run results/experiments/segmenters_seed1.toml            # what is missing
    python -m policy.experiment run FILE --only 'hsv-*' --workers 2                     # some runs
    python -m policy.experiment status FILE                                             # done / planned
    python -m policy.experiment report FILE                                             # from kept runs only
    python -m policy.experiment keep FILE                                               # keep partial runs too
    python -m policy.experiment restore FILE                                            # kept runs back to runs/

A file (see results/experiments/README.md for the whole format)::

    title = "Four segmenters in scene D, seed 1"
    runs = "runs/segmenters_seed1"          # run folders go here; kept copies under results/<runs>

    [defaults]                              # policy.eval_config.EvalConfig fields of every run
    search = "ours"
    seed = 1

    [[grid]]                                # the product of its list-valued fields (tasks: a list of lists)
    segmenter = ["hsv", "oracle"]
    protocol = ["tasks", "neutral", "chains"]
    episodes = { tasks = 10, neutral = 1000, chains = 1000 }    # per protocol, or one number
    name = "{segmenter}-{protocol}"         # the run folder's name (default: the list fields' values)

    [[run]]                                 # one run, named (its fields as a grid's, no lists)
    name = "lcbc-neutral"
    policy = "lcbc"
    protocol = "neutral"

    [[report]]
    kind = "compare"                        # policy.tools.compare: runs side by side, paired tests
    out = "results/policy/seed1_hsv_oracle.md"
    subset = { tasks = 10, neutral = 1000, chains = 1000 }
    runs = ["hsv-*", "oracle-*"]            # run names or patterns (default: every run)

``run`` runs, in the file's order, every run not yet complete through ``policy.runner.run_eval``:
resumable (a run folder resumes where it stopped), with progress bars, on local processes or Ray
(``--executor ray``). A run whose live folder is missing but whose kept copy exists is restored
first, so a new machine resumes from what was kept. Each finished run's small files (config,
summary, episodes gzipped) are kept under ``results/<runs>/<name>``, and so is the run at hand when
``run`` is stopped (Ctrl-C, SIGTERM). ``report`` writes the reports from the kept runs alone (no
data set, no simulator), naming this file as what made them; a run still short of its episodes
shows as partial in the reports. ``status`` lists each run's episodes, kept and live, and planned.
"""

from __future__ import annotations

import argparse
import fnmatch
import gzip
import importlib
import itertools
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

KEPT_FILES = ("config.json", "summary.json", "summary.md")
#: report kinds: "module:function" of a writer ``fn(runs, out, options, made_by)`` (imported when used)
REPORTS: dict[str, str] = {
    "compare": "policy.tools.compare:experiment_report",
    "shift_runs": "policy.tools.shift_runs:experiment_report",
    "scaling": "policy.tools.scaling:experiment_report",
    "calvin": "policy.tools.calvin_report:experiment_report",
    "search_ac": "policy.tools.search_ac:experiment_report",
}
TOP_KEYS = ("title", "description", "runs", "defaults", "step", "grid", "run", "report")
STEP_KEYS = ("name", "command", "creates", "keep")
#: a training step's small files, kept beside the runs (its weights are not: a recipe retrains bit for bit)
STEP_FILES = ("report.json", "history.json", "curve.png")
GRID_KEYS = ("name", "episodes")
REPORT_KEYS = {"compare": ("kind", "out", "subset", "runs", "labels", "readme", "choose"),
               "shift_runs": ("kind", "out", "runs", "segmenters", "tasks_shifts", "search", "seed", "neutral",
                              "tasks_per", "shifts", "layouts", "layout_segmenters", "versus", "protocols"),
               "scaling": ("kind", "out", "runs", "sizes", "segmenters", "presets", "lcbc", "tasks_per", "neutral",
                           "seed", "protocols"),
               "calvin": ("kind", "out", "runs", "beside", "experts", "subset"),
               "search_ac": ("kind", "out", "runs", "base", "references", "labels", "title")}


class ExperimentError(ValueError):
    """A bad experiment file or command: the message names the bad value and the valid choices."""


@dataclass(frozen=True)
class Run:
    name: str
    cfg: Any  # policy.eval_config.EvalConfig


@dataclass(frozen=True)
class Step:
    """A command that makes what runs need (a data set, trained weights), run before the runs when what it
    ``creates`` is missing; ``keep``: a folder whose small files (STEP_FILES) are kept under results/."""

    name: str
    command: tuple[str, ...]  # a python -m command's arguments, after "python -m"
    creates: str
    keep: str | None = None


@dataclass(frozen=True)
class Report:
    kind: str
    out: Path
    options: dict[str, Any]


@dataclass(frozen=True)
class Experiment:
    path: Path
    title: str
    runs_dir: Path  # live run folders (runs/...)
    runs: tuple[Run, ...]
    reports: tuple[Report, ...]
    steps: tuple[Step, ...] = ()

    @property
    def kept_dir(self) -> Path:
        """Where the runs are kept: results/<runs>."""
        return Path("results") / self.runs_dir

    def live(self, run: Run) -> Path:
        return self.runs_dir / run.name

    def kept(self, run: Run) -> Path:
        return self.kept_dir / run.name

    def select(self, patterns) -> list[Run]:
        """The runs whose names match any of ``patterns`` (all when none); a pattern matching none is an error."""
        if not patterns:
            return list(self.runs)
        for p in patterns:
            if not any(fnmatch.fnmatchcase(r.name, p) for r in self.runs):
                raise ExperimentError(f"{self.path}: no run matches {p!r}; its runs: "
                                      f"{', '.join(r.name for r in self.runs)}")
        return [r for r in self.runs if any(fnmatch.fnmatchcase(r.name, p) for p in patterns)]


# ----------------------------------------------------------------------------------------- reading
def load(path: str | Path) -> Experiment:
    """Read and check an experiment file (every run's config is checked as EvalConfig fields)."""
    import tomllib

    from policy.eval_config import ConfigError, EvalConfig
    from policy.run_folder import slug

    path = Path(path)
    if not path.is_file():
        raise ExperimentError(f"experiment file {path} does not exist")
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ExperimentError(f"{path} is not valid TOML: {e}") from None
    bad = sorted(set(doc) - set(TOP_KEYS))
    if bad:
        raise ExperimentError(f"{path}: unknown key(s) {', '.join(bad)}; valid: {', '.join(TOP_KEYS)}")
    if not isinstance(doc.get("runs"), str) or not doc["runs"].startswith("runs/"):
        raise ExperimentError(f"{path}: 'runs' must name a folder under runs/ (e.g. \"runs/{path.stem}\"), "
                              f"got {doc.get('runs')!r}")
    defaults = doc.get("defaults", {})
    for key in ("out",):
        if key in defaults:
            raise ExperimentError(f"{path}: [defaults] cannot set {key!r}: each run's folder is <runs>/<name>")
    runs: list[Run] = []
    for g, grid in enumerate(doc.get("grid", [])):
        where = f"{path} [[grid]] {g + 1}"
        axes = {k: v for k, v in grid.items() if k not in GRID_KEYS}
        lists = [k for k, v in axes.items() if _is_axis(k, v)]
        template = grid.get("name") or "-".join("{" + k + "}" for k in lists) or path.stem
        for values in itertools.product(*(axes[k] for k in lists)):
            fields = {**defaults, **{k: v for k, v in axes.items() if k not in lists}, **dict(zip(lists, values))}
            episodes = grid.get("episodes")
            if isinstance(episodes, dict):
                proto = fields.get("protocol", "tasks")
                if proto not in episodes:
                    raise ExperimentError(f"{where}: episodes gives no count for protocol {proto!r} "
                                          f"(it gives {', '.join(episodes)})")
                episodes = episodes[proto]
            if episodes is not None:
                fields["episodes"] = episodes
            values = {k: slug(str(v)) for k, v in fields.items()}
            values.update({f"{k}_stem": slug(Path(str(v)).stem) for k, v in fields.items() if isinstance(v, str)})
            try:
                name = template.format(**values)
            except KeyError as e:
                raise ExperimentError(f"{where}: name {template!r} names {e.args[0]!r}, not a field of its "
                                      "runs") from None
            try:
                cfg = EvalConfig.from_dict(fields, where=where)
            except ConfigError as e:
                raise ExperimentError(str(e)) from None
            runs.append(Run(name, cfg.with_(out=str(Path(doc["runs"]) / name))))
    for k, table in enumerate(doc.get("run", [])):  # one run each, named
        where = f"{path} [[run]] {k + 1}"
        if not isinstance(table.get("name"), str) or not table["name"]:
            raise ExperimentError(f"{where}: a [[run]] needs a name (its folder under {doc['runs']})")
        try:
            cfg = EvalConfig.from_dict({**defaults, **{k2: v for k2, v in table.items() if k2 != "name"}}, where=where)
        except ConfigError as e:
            raise ExperimentError(str(e)) from None
        runs.append(Run(table["name"], cfg.with_(out=str(Path(doc["runs"]) / table["name"]))))
    names = [r.name for r in runs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ExperimentError(f"{path}: two runs are named {', '.join(twice)}; give the grid a name template "
                              "that tells them apart")
    reports = []
    for k, rep in enumerate(doc.get("report", [])):
        where = f"{path} [[report]] {k + 1}"
        kind = rep.get("kind")
        if kind not in REPORTS:
            raise ExperimentError(f"{where}: unknown report kind {kind!r}; choose one of: {', '.join(REPORTS)}")
        bad = sorted(set(rep) - set(REPORT_KEYS[kind]))
        if bad:
            raise ExperimentError(f"{where}: unknown key(s) {', '.join(bad)} for a {kind} report; valid: "
                                  f"{', '.join(REPORT_KEYS[kind])}")
        if not isinstance(rep.get("out"), str):
            raise ExperimentError(f"{where}: 'out' (the report's file) is missing")
        options = {k: v for k, v in rep.items() if k not in ("kind", "out")}
        for p in options.get("runs", []):
            if not any(fnmatch.fnmatchcase(n, p) for n in names):
                raise ExperimentError(f"{where}: no run matches {p!r}; the runs: {', '.join(names)}")
        reports.append(Report(kind, Path(rep["out"]), options))
    steps = []
    for k, table in enumerate(doc.get("step", [])):
        where = f"{path} [[step]] {k + 1}"
        bad = sorted(set(table) - set(STEP_KEYS))
        if bad:
            raise ExperimentError(f"{where}: unknown key(s) {', '.join(bad)}; valid: {', '.join(STEP_KEYS)}")
        command = table.get("command")
        if not (isinstance(command, list) and command and all(isinstance(x, str) for x in command)):
            raise ExperimentError(f"{where}: command must be a list of strings, the arguments after "
                                  f"`python -m` (e.g. [\"policy.tools.train_lcbc\", \"--fold\", \"C\"])")
        if not isinstance(table.get("creates"), str):
            raise ExperimentError(f"{where}: creates (the file the step makes; it is skipped when it exists) "
                                  "is missing")
        steps.append(Step(table.get("name", command[0]), tuple(command), table["creates"], table.get("keep")))
    return Experiment(path, doc.get("title", path.stem), Path(doc["runs"]), tuple(runs), tuple(reports),
                      tuple(steps))


LIST_FIELDS = ("tasks", "search_scenes")  # EvalConfig fields whose value is a list: an axis of them is a list of lists


def _is_axis(key: str, value: Any) -> bool:
    """Whether a grid's ``key = value`` is an axis (a list of values) or one value."""
    if not isinstance(value, list):
        return False
    return key not in LIST_FIELDS or all(isinstance(v, list) for v in value)


# ----------------------------------------------------------------------------------------- keeping
def keep(exp: Experiment, run: Run) -> bool:
    """Copy a run's small files to its kept folder (episodes gzipped, deterministic bytes); atomic per file.
    False when the run has no live folder."""
    from policy.run_folder import KEPT_RESULT_FILE, RESULT_FILE
    from sim.cache import atomic_write_bytes

    src, dst = exp.live(run), exp.kept(run)
    if not (src / "config.json").is_file():
        return False
    dst.mkdir(parents=True, exist_ok=True)
    for name in KEPT_FILES:
        if (src / name).is_file():
            atomic_write_bytes(dst / name, (src / name).read_bytes())
    if (src / RESULT_FILE).is_file():
        atomic_write_bytes(dst / KEPT_RESULT_FILE, gzip.compress((src / RESULT_FILE).read_bytes(), 9, mtime=0))
    return True


def restore(exp: Experiment, run: Run) -> bool:
    """Put a kept run back as its live folder when that is missing (a new machine); True when restored."""
    from policy.run_folder import KEPT_RESULT_FILE, RESULT_FILE
    from sim.cache import atomic_write_bytes

    src, dst = exp.kept(run), exp.live(run)
    if (dst / "config.json").is_file() or not (src / "config.json").is_file():
        return False
    dst.mkdir(parents=True, exist_ok=True)
    if (src / KEPT_RESULT_FILE).is_file():
        atomic_write_bytes(dst / RESULT_FILE, gzip.decompress((src / KEPT_RESULT_FILE).read_bytes()))
    for name in KEPT_FILES:  # config.json last: a folder with a config is a restored one
        if (src / name).is_file():
            atomic_write_bytes(dst / name, (src / name).read_bytes())
    return True


# ----------------------------------------------------------------------------------------- status
def planned(run: Run) -> int:
    from policy.protocols import get_protocol

    p = get_protocol(run.cfg.protocol)
    return p.planned(run.cfg.episodes or p.default_episodes, run.cfg.tasks)


def count(folder: Path) -> int | None:
    """Episodes a run folder (live or kept) holds; None when there is none."""
    from policy.run_folder import load_run

    try:
        return len({r["id"] for r in load_run(folder)[1]})
    except ValueError:
        return None


def status_rows(exp: Experiment, runs=None) -> list[dict[str, Any]]:
    out = []
    for run in runs or exp.runs:
        live, kept, n = count(exp.live(run)), count(exp.kept(run)), planned(run)
        best = max(x or 0 for x in (live, kept))
        out.append({"name": run.name, "live": live, "kept": kept, "planned": n, "complete": best >= n,
                    "command": run.cfg.command()})
    return out


# ----------------------------------------------------------------------------------------- commands
def keep_step(step: Step) -> bool:
    """Keep a step's small files (STEP_FILES of its ``keep`` folder, under runs/) at results/<folder>."""
    from sim.cache import atomic_write_bytes

    if not step.keep or not Path(step.keep).is_dir():
        return False
    dst = Path("results") / step.keep
    dst.mkdir(parents=True, exist_ok=True)
    for name in STEP_FILES:
        if (Path(step.keep) / name).is_file():
            atomic_write_bytes(dst / name, (Path(step.keep) / name).read_bytes())
    return True


def run_steps(exp: Experiment, runs: list[Run]) -> None:
    """Run, in the file's order, each step whose output is missing and that ``runs`` need: a step whose
    ``creates`` a run's field names (its weights, say) runs for those runs only; any other step (a data
    set's build, whose marker file no run names) runs for every selection."""
    import subprocess

    def named(rs) -> set[str]:
        return {v for r in rs for v in r.cfg.as_dict().values() if isinstance(v, str)}

    chosen, every = named(runs), named(exp.runs)
    needed = [s for s in exp.steps if s.creates in chosen or s.creates not in every]
    for step in needed:
        if Path(step.creates).exists():
            continue
        print(f"== step {step.name}: python -m {' '.join(step.command)}", file=sys.stderr)
        try:
            rc = subprocess.run([sys.executable, "-m", *step.command]).returncode
        finally:
            keep_step(step)
        if rc != 0:
            raise ExperimentError(f"step {step.name} failed (exit {rc}): python -m {' '.join(step.command)}")
        if not Path(step.creates).exists():
            raise ExperimentError(f"step {step.name} ended without creating {step.creates}")


def run_all(exp: Experiment, runs: list[Run], **how: Any) -> int:
    """Run every run of ``runs`` that is not complete; ``how``: EvalConfig fields of how runs are made
    (workers, executor, address, limit). Keeps each run as it finishes, and the one at hand when stopped."""
    import signal

    from policy.runner import run_eval

    def stop(signum, frame):  # SIGTERM as Ctrl-C: the run at hand is kept before the process ends
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, stop)
    try:
        run_steps(exp, runs)
        for k, run in enumerate(runs):
            if restore(exp, run):
                print(f"{run.name}: restored from {exp.kept(run)}", file=sys.stderr)
            done = count(exp.live(run)) or 0
            if done >= planned(run) and (exp.kept(run) / "summary.json").is_file():
                continue
            print(f"== [{k + 1}/{len(runs)}] {run.name}: {done} of {planned(run)} episodes", file=sys.stderr)
            cfg = run.cfg.with_(**{k: v for k, v in how.items() if v is not None})
            try:
                run_eval(cfg)
            finally:
                keep(exp, run)
    finally:
        signal.signal(signal.SIGTERM, old)
    return 0


def readme_marker(rep: Report) -> str:
    """The name of the README block a report writes: ``<!-- policy.experiment OUT: begin -->`` ... ``end``."""
    return f"policy.experiment {rep.out.as_posix()}"


def write_reports(exp: Experiment, root: Path | None = None) -> list[Path]:
    """Write the reports from the kept runs alone; returns the text files written (each report's
    Markdown and JSON; pictures beside them are not listed). ``root``: write each report
    under this folder instead (at its path below it; a README a report updates is copied there first),
    so that a check can compare them with the committed ones."""
    import shutil

    made_by = f"python -m policy.experiment report {exp.path.as_posix()}"
    written = []
    for rep in exp.reports:
        out, options = rep.out, dict(rep.options)
        options["marker"] = readme_marker(rep)
        if root is not None:
            out = Path(root) / rep.out
            if rep.out.is_file():  # a report that writes a block of a file leaves the rest as committed
                out.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(rep.out, out)
            if options.get("readme"):
                copy = Path(root) / options["readme"]
                copy.parent.mkdir(parents=True, exist_ok=True)
                if Path(options["readme"]).is_file():
                    shutil.copyfile(options["readme"], copy)
                options["readme"] = str(copy)
        chosen = exp.select(rep.options.get("runs"))
        folders = [(run.name, exp.kept(run)) for run in chosen if (exp.kept(run) / "config.json").is_file()]
        if not folders:
            print(f"{out}: no kept run yet; not written", file=sys.stderr)
            continue
        module, _, fn = REPORTS[rep.kind].partition(":")
        writer = getattr(importlib.import_module(module), fn)
        options.pop("runs", None)
        if rep.kind == "search_ac":  # a setting is complete only when every planned run of it is kept
            options["not_kept"] = [(run.name, run.cfg.search) for run in chosen
                                   if not (exp.kept(run) / "config.json").is_file()]
        if rep.kind != "compare":
            options.pop("marker", None)
        written += writer(folders, out, options, made_by)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.experiment", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    for name, text in (("run", "run what is missing"), ("status", "each run's episodes, done and planned"),
                       ("report", "write the reports from kept runs only"),
                       ("keep", "keep every run's small files under results/, partial ones too"),
                       ("restore", "put kept runs back under runs/ where their live folder is missing")):
        p = sub.add_parser(name, help=text)
        p.add_argument("file", help="an experiment file (results/experiments/*.toml)")
        if name in ("run", "status", "keep", "restore"):
            p.add_argument("--only", action="append", help="run names or patterns (repeatable; default: every run)")
        if name == "run":
            p.add_argument("--workers", type=int, help="worker processes per run (default: EvalConfig's)")
            p.add_argument("--executor", help="local (default) or ray")
            p.add_argument("--address", help="Ray cluster address (with --executor ray)")
            p.add_argument("--limit", type=int, help="stop each run at its first K episodes this time (it stays "
                           "planned at its full size)")
            p.add_argument("--dry-run", action="store_true", help="print each run's policy.eval command; run nothing")
        if name == "status":
            p.add_argument("--commands", action="store_true", help="also print each run's policy.eval command")
    args = ap.parse_args(argv)
    try:
        exp = load(args.file)
        if args.command == "report":
            for path in write_reports(exp):
                print(f"wrote {path}")
            return 0
        runs = exp.select(args.only)
        if args.command == "keep":
            kept = [r.name for r in runs if keep(exp, r)]
            steps = [s.name for s in exp.steps if keep_step(s)]
            print(f"kept {len(kept)} runs under {exp.kept_dir}" + (f" and {len(steps)} steps' files" if steps else ""))
            return 0
        if args.command == "restore":
            back = [r.name for r in runs if restore(exp, r)]
            print(f"restored {len(back)} runs under {exp.runs_dir}")
            return 0
        if args.command == "status":
            for row in status_rows(exp, runs):
                live = "-" if row["live"] is None else row["live"]
                kept = "-" if row["kept"] is None else row["kept"]
                mark = "done" if row["complete"] else ""
                print(f"{row['name']:<32} live {live!s:>6}  kept {kept!s:>6}  of {row['planned']:>6}  {mark}")
                if args.commands:
                    print(f"    {row['command']}")
            return 0
        if args.dry_run:
            for r in runs:
                print(r.cfg.command())
            return 0
        return run_all(exp, runs, workers=args.workers, executor=args.executor, address=args.address,
                       limit=args.limit)
    except ValueError as e:  # ExperimentError, policy.eval_config.ConfigError
        ap.error(str(e))
    except KeyboardInterrupt:
        print("stopped; the run at hand was kept. Rerun the same command to resume.", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

