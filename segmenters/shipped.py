"""The learned segmenters' shipped checkpoints by name: ``weights=sim`` or ``weights=sim_rand``.

A shipped checkpoint of segmenter ``kind`` named ``NAME`` is ``segmenters/weights/<kind>_<NAME>.pt``
(with its report beside it). ``sim`` is the default one; ``sim_rand`` is the one trained with domain
randomisation (issue 25). Any other value of a ``weights`` option is a checkpoint path.
"""

from __future__ import annotations

import re
from pathlib import Path

WEIGHTS_DIR = Path(__file__).with_name("weights")
_NAME = re.compile(r"[a-z][a-z0-9_]*")


def shipped_names(kind: str) -> list[str]:
    """Names of ``kind``'s shipped checkpoints, sorted (``sim`` first)."""
    names = {p.stem[len(kind) + 1:] for p in WEIGHTS_DIR.glob(f"{kind}_*.pt")}
    return sorted(names, key=lambda n: (n != "sim", n))


def shipped_path(kind: str, name: str) -> Path:
    """Where ``kind``'s shipped checkpoint ``name`` lies (whether or not it is there yet)."""
    if not _NAME.fullmatch(name):
        raise ValueError(f"shipped weights name {name!r} must be lower-case letters, digits and underscores")
    return WEIGHTS_DIR / f"{kind}_{name}.pt"


def resolve(kind: str, weights: str) -> Path:
    """The checkpoint file of a ``weights`` option: a shipped name or a path. A bare name (no
    folder, no suffix) that is not shipped is a ValueError naming the shipped ones."""
    weights = weights or "sim"
    if _NAME.fullmatch(weights):
        path = shipped_path(kind, weights)
        if path.exists() or weights == "sim":
            return path
        raise ValueError(f"{kind} weights {weights!r}: no shipped checkpoint of that name ({path}); choose one of "
                         f"{', '.join(shipped_names(kind)) or 'none'} or give a checkpoint path")
    return Path(weights).expanduser()


def install(kind: str, name: str, weights: Path) -> Path:
    """Ship a training run's ``weights`` as ``kind``'s checkpoint ``name``, each file atomically, with
    the run's files beside it: ``report.json`` -> ``<kind>_<name>.json``, ``report.md`` -> ``.md`` and,
    where there is one, ``<weights stem>.scorer.json`` (fastsam's prompt scorer) -> ``.scorer.json``."""
    import os
    import shutil

    weights = Path(weights)
    dest = shipped_path(kind, name)
    beside = {".json": weights.with_name("report.json"), ".md": weights.with_name("report.md"),
              ".scorer.json": weights.with_name(weights.stem + ".scorer.json")}
    pairs = [(weights, dest), *((src, dest.with_name(dest.stem + sfx)) for sfx, src in beside.items() if src.is_file())]
    for src, to in pairs:
        tmp = to.with_name(to.name + ".tmp")
        shutil.copyfile(src, tmp)
        os.replace(tmp, to)
    return dest
