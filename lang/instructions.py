"""Load and validate instruction sets: JSON files ``{task: [phrasing, ...]}``.

The format is deliberately plain so that other packages (e.g. the demonstration generator,
``sim.demos.collect``) can read the same files by path with nothing but ``json``:

    {"open_drawer": ["open the drawer", "pull the drawer open", ...], ...}

Task names are JSON keys, phrasings are non-empty strings. Within a file a phrasing may appear
only once (after normalisation: lower case, whitespace collapsed), and never under two tasks.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Iterable, Mapping

DATA_DIR = Path(__file__).resolve().parent / "data"
TRAIN_PATH = DATA_DIR / "train.json"
TEST_PATH = DATA_DIR / "test.json"
OOD_PATH = DATA_DIR / "ood.json"  # out-of-domain probes: reporting only
OOD_TRAIN_PATH = DATA_DIR / "ood_train.json"  # out-of-domain sentences that calibrate the gate
OOD_HELDOUT_PATH = DATA_DIR / "ood_heldout.json"  # out-of-domain sentences for the gate's held-out rates
DEV_PATH = DATA_DIR / "dev_independent.json"  # written apart from train; its misses chose train phrasings: development
TEST_FRESH_PATH = DATA_DIR / "test_fresh.json"  # written apart from everything, typos as typed: held out, no choice

MIN_TRAIN_PER_TASK = 10
MIN_TEST_PER_TASK = 3

InstructionSet = dict[str, list[str]]


class InstructionSetError(ValueError):
    """An instruction file that is missing, not JSON, or not ``{task: [phrasing, ...]}``."""


def normalize(text: str) -> str:
    """Lower case with runs of whitespace collapsed: the form used to compare phrasings."""
    return " ".join(text.lower().split())


def validate(
    instructions: Mapping[str, object],
    *,
    source: str = "<instructions>",
    min_per_task: int = 1,
    tasks: Iterable[str] | None = None,
) -> InstructionSet:
    """Check an instruction set and return it as a plain ``dict[str, list[str]]``.

    Raises InstructionSetError naming ``source`` and the offending task or phrasing when the
    mapping is empty, a task has fewer than ``min_per_task`` phrasings, a phrasing is not a
    non-empty string, a phrasing repeats, one phrasing belongs to two tasks, or (when ``tasks``
    is given) the task names differ from ``tasks``.
    """
    if not isinstance(instructions, Mapping) or not instructions:
        raise InstructionSetError(f"{source}: expected a non-empty JSON object {{task: [phrasing, ...]}}")
    seen: dict[str, str] = {}
    out: InstructionSet = {}
    for task, phrasings in instructions.items():
        if not isinstance(task, str) or not task.strip():
            raise InstructionSetError(f"{source}: task names must be non-empty strings, got {task!r}")
        if not isinstance(phrasings, list):
            raise InstructionSetError(f"{source}: task {task!r}: expected a list of phrasings, "
                                      f"got {type(phrasings).__name__}")
        if len(phrasings) < min_per_task:
            raise InstructionSetError(
                f"{source}: task {task!r} has {len(phrasings)} phrasings; at least {min_per_task} are required"
            )
        for p in phrasings:
            if not isinstance(p, str) or not p.strip():
                raise InstructionSetError(f"{source}: task {task!r}: phrasings must be non-empty strings, got {p!r}")
            key = normalize(p)
            if key in seen:
                where = "twice" if seen[key] == task else f"also under task {seen[key]!r}"
                raise InstructionSetError(f"{source}: task {task!r}: phrasing {p!r} appears {where}")
            seen[key] = task
        out[task] = [str(p) for p in phrasings]
    if tasks is not None:
        expected = list(tasks)
        missing = sorted(set(expected) - set(out))
        extra = sorted(set(out) - set(expected))
        if missing or extra:
            raise InstructionSetError(f"{source}: task names differ from the expected ones; missing: {missing}, "
                                      f"unknown: {extra}")
    return out


def _read_json(path: Path, what: str):
    if not path.is_file():
        raise InstructionSetError(f"{what} not found: {path}")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InstructionSetError(f"{path}: not valid JSON ({exc})") from exc


def load_instructions(
    path: str | Path = TRAIN_PATH, *, min_per_task: int = 1, tasks: Iterable[str] | None = None
) -> InstructionSet:
    """Read and validate an instruction file (see :func:`validate`)."""
    path = Path(path)
    data = _read_json(path, "instruction file")
    return validate(data, source=str(path), min_per_task=min_per_task, tasks=tasks)


def load_train(path: str | Path = TRAIN_PATH) -> InstructionSet:
    """The train set: at least MIN_TRAIN_PER_TASK phrasings per task."""
    return load_instructions(path, min_per_task=MIN_TRAIN_PER_TASK)


def load_test(path: str | Path = TEST_PATH) -> InstructionSet:
    """The held-out test set: at least MIN_TEST_PER_TASK phrasings per task."""
    return load_instructions(path, min_per_task=MIN_TEST_PER_TASK)


def load_fresh(path: str | Path = TEST_FRESH_PATH) -> tuple[InstructionSet, dict[str, list[int]]]:
    """The fresh held-out set: ``({task: [phrasing, ...]}, {task: [its writer's count of typing errors, ...]})``
    from ``{"about": ..., "tasks": {task: [{"text", "typos"}, ...]}}``."""
    path = Path(path)
    data = _read_json(path, "instruction file")
    if not (isinstance(data, dict) and isinstance(data.get("tasks"), dict)):
        shape = '{"about": ..., "tasks": {task: [{"text", "typos"}, ...]}}'
        raise InstructionSetError(f"{path}: expected {shape}")
    bad = [(t, x) for t, xs in data["tasks"].items() for x in (xs if isinstance(xs, list) else [xs])
           if not (isinstance(x, dict) and isinstance(x.get("text"), str) and isinstance(x.get("typos"), int))]
    if bad:
        raise InstructionSetError(f"{path}: task {bad[0][0]!r}: {bad[0][1]!r} is not {{\"text\": str, \"typos\": int}}")
    texts = validate({t: [x["text"] for x in xs] for t, xs in data["tasks"].items()}, source=str(path))
    return texts, {t: [x["typos"] for x in xs] for t, xs in data["tasks"].items()}


def load_ood(path: str | Path = OOD_PATH) -> list[str]:
    """Out-of-domain sentences (``ood.json`` probes, ``ood_train.json``, ``ood_heldout.json``): a
    JSON list of non-empty strings, or of ``{"text": ..., "kind": ...}`` objects."""
    return load_ood_kinds(path)[0]


def load_ood_kinds(path: str | Path = OOD_PATH) -> tuple[list[str], list[str]]:
    """(sentences, kinds) of an out-of-domain file; plain strings have the kind ``"unlabelled"``."""
    path = Path(path)
    data = _read_json(path, "out-of-domain file")
    ok = isinstance(data, list) and data and all(
        (isinstance(s, str) and s.strip())
        or (isinstance(s, dict) and isinstance(s.get("text"), str) and s["text"].strip()
            and isinstance(s.get("kind", ""), str)) for s in data)
    if not ok:
        raise InstructionSetError(f"{path}: expected a non-empty JSON list of non-empty strings "
                                  "or of {\"text\": ..., \"kind\": ...} objects")
    texts = [s if isinstance(s, str) else s["text"] for s in data]
    kinds = ["unlabelled" if isinstance(s, str) else s.get("kind") or "unlabelled" for s in data]
    return texts, kinds


def check_disjoint(train: Mapping[str, list[str]], test: Mapping[str, list[str]]) -> None:
    """Raise InstructionSetError if any test phrasing also appears (normalised) in train."""
    train_keys = {normalize(p): t for t, ps in train.items() for p in ps}
    shared = [(t, p) for t, ps in test.items() for p in ps if normalize(p) in train_keys]
    if shared:
        shown = "; ".join(f"{t}: {p!r}" for t, p in shared[:5])
        raise InstructionSetError(f"{len(shared)} test phrasings also appear in train, e.g. {shown}")


def flatten(instructions: Mapping[str, list[str]]) -> tuple[list[str], list[str]]:
    """(texts, task labels), task by task in the mapping's order."""
    texts = [p for ps in instructions.values() for p in ps]
    labels = [t for t, ps in instructions.items() for _ in ps]
    return texts, labels


def fingerprint(instructions: Mapping[str, list[str]]) -> str:
    """SHA-256 of the set's canonical JSON (task order and phrasing order matter)."""
    canon = json.dumps({t: list(ps) for t, ps in instructions.items()}, ensure_ascii=False, separators=(",", ":"))
    return hashlib.sha256(canon.encode("utf-8")).hexdigest()
