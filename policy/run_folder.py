"""Run folders: their names, their files, appending and resuming, refusing other settings, the summary.

A run folder holds ``config.json`` (``policy.run_config.RunConfig.as_json()``: what decides its
episodes), ``episodes.jsonl`` (one line per finished episode, appended and synced as episodes end),
and ``summary.json`` / ``summary.md`` (rewritten every ``SUMMARY_EVERY`` episodes and at the end). A
kept copy under ``results/runs/`` holds the same files with the episodes gzipped
(``episodes.jsonl.gz``); ``load_run`` reads either. This module is the one place that knows them.
"""

from __future__ import annotations

import gzip
import json
import os
import sys
from pathlib import Path
from typing import Any

RESULT_FILE = "episodes.jsonl"
KEPT_RESULT_FILE = "episodes.jsonl.gz"  # a kept run's episodes (results/runs/...)
STALE_FILE = "episodes.rerouted.jsonl"  # rows set aside because the router now routes them otherwise
SUMMARY_EVERY = 20  # episodes between partial summaries


def slug(spec: str) -> str:
    """A spec such as ``full:alpha=0.99`` as a folder-name part (``full_alpha-0.99``)."""
    return spec.replace(":", "_").replace(",", "_").replace("=", "-").replace("/", "-")


def default_out(who: str, protocol: str, how: str, seed: int, scene: str = "D", search_scenes=None,
                shift: str = "clean", env: str = "calvin-like") -> str:
    """runs/eval/<who>-<protocol>-<how>-seed<seed>, with -scene<S>, -search<S...>, -shift<name> and
    -env<name> off the defaults (who, how: the segmenter and search spec, or a learned policy's name
    and execution)."""
    out = f"runs/eval/{slug(who)}-{protocol}-{slug(how)}-seed{seed}"
    if scene != "D":
        out += f"-scene{slug(scene)}"
    if search_scenes:
        out += f"-search{''.join(search_scenes)}"
    if shift != "clean":
        out += f"-shift{slug(Path(shift).stem if shift.endswith('.json') else shift)}"
    if env != "calvin-like":
        out += f"-env{slug(env)}"
    return out


# ----------------------------------------------------------------------------------------- episodes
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
    return _unique(rows)


def _unique(rows: list[dict]) -> list[dict]:
    seen, unique = set(), []
    for r in rows:
        if r["id"] not in seen:
            seen.add(r["id"])
            unique.append(r)
    return unique


def append_row(f, row: dict) -> None:
    f.write(json.dumps(row) + "\n")
    f.flush()
    os.fsync(f.fileno())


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


def read_episodes(folder: str | Path) -> list[dict]:
    """The episode rows of a run folder, live (episodes.jsonl) or kept (episodes.jsonl.gz), in file order;
    a line cut by a kill is skipped (the run reruns that episode); [] when it has none. Read only."""
    folder = Path(folder)
    plain, kept = folder / RESULT_FILE, folder / KEPT_RESULT_FILE
    text = ""
    if plain.is_file():
        text = plain.read_text()
    elif kept.is_file():
        text = gzip.decompress(kept.read_bytes()).decode()
    rows = []
    for line in text.splitlines():
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return rows


def load_run(folder: str | Path) -> tuple[dict, list[dict]]:
    """(config, per-episode rows) of a run folder, finished or not, live or kept (``read_episodes``)."""
    folder = Path(folder)
    cfg_path = folder / "config.json"
    if not cfg_path.is_file():
        raise ValueError(f"{folder} is not a policy.eval run folder (no config.json)")
    return json.loads(cfg_path.read_text()), read_episodes(folder)


# ----------------------------------------------------------------------------------------- config
def check_folder(out: Path, run_config) -> None:
    """A ValueError when ``out`` holds a run with other settings (naming the fields that differ) or a
    config.json this version cannot read; nothing when it is new or the same run."""
    from policy.run_config import RunConfig

    cfg_path = out / "config.json"
    if not cfg_path.is_file():
        return
    try:
        old = RunConfig.from_json(json.loads(cfg_path.read_text()))
    except ValueError as e:
        raise ValueError(f"{cfg_path}: {e}; give another --out") from None
    diff = old.differences(run_config)
    if diff:
        raise ValueError(f"{out} holds a run with other settings ({', '.join(diff)} differ); "
                         "give another --out or the same settings to resume it")


def check_data(out: Path, config: dict, data: Path) -> None:
    """A ValueError when the folder's run was made on other data; a folder written before runs
    recorded their data set's identity takes this one's."""
    from policy.run_config import same_data
    from sim.cache import atomic_write_text

    cfg_path = out / "config.json"
    if not cfg_path.is_file():
        return
    stored = json.loads(cfg_path.read_text())
    same = same_data(stored, config)
    if same is None:  # written before runs recorded it: it ran on this data set
        atomic_write_text(cfg_path, json.dumps({**stored, "data_identity": config["data_identity"]}, indent=1) + "\n")
    elif not same:
        raise ValueError(f"{out} was run on other data: the data set at {data} does not hold the frames it was "
                         "made on (data_identity differs; a data set rebuilt on another machine can differ). "
                         "Give another --out, or the --data it was made on")


def write_config(out: Path, config: dict) -> None:
    from sim.cache import atomic_write_text

    out.mkdir(parents=True, exist_ok=True)
    if not (out / "config.json").is_file():
        atomic_write_text(out / "config.json", json.dumps(config, indent=1) + "\n")


# ----------------------------------------------------------------------------------------- summary
def summary_holds(path: Path, episodes: int) -> bool:
    """Whether the summary at ``path`` exists and counts ``episodes`` episodes."""
    try:
        return json.loads(path.read_text()).get("episodes") == episodes
    except (OSError, ValueError):
        return False


def previous_wall(out: Path) -> float:
    """Wall seconds the earlier runs into this folder took (0 for a new one)."""
    try:
        return float(json.loads((out / "summary.json").read_text()).get("wall_seconds", 0.0))
    except (OSError, ValueError):
        return 0.0


def write_summary(out: Path, config: dict, rows, wall_total: float, workers: int, label: str, argv=None,
                  planned: int | None = None, command: str | None = None) -> None:
    """summary.json and summary.md of the rows so far; ``wall_total`` adds up every run into this folder;
    ``command`` (or ``argv``) is the command that makes the run."""
    from policy.summary import markdown, summarize
    from sim.cache import atomic_write_text

    rows = list(rows)
    if command is None:
        command = "python -m policy.eval " + " ".join(argv if argv is not None else sys.argv[1:])
    meta: dict[str, Any] = {
        "env": config.get("env", "calvin-like"), "policy": config.get("policy", "search"),
        "segmenter": config["segmenter"], "segmenter_label": label, "protocol": config["protocol"],
        "search": config["search"], "search_config": config["search_config"], "seed": config["seed"],
        "max_steps": config["max_steps"], "routing": config["routing"], "scene": config.get("scene", "D"),
        "search_scenes": config.get("search_scenes"), "instructions": config.get("instructions", "test"),
        "shift": (config.get("shift") or {}).get("name", "clean"), "workers": workers,
        "wall_seconds": wall_total, "command": command.strip(), "planned_episodes": planned,
        "complete": planned is None or len(rows) >= planned}
    s = summarize(rows, meta)
    atomic_write_text(out / "summary.json", json.dumps(s, indent=1) + "\n")
    atomic_write_text(out / "summary.md", markdown(s))
