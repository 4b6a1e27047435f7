"""The settings of one policy.eval run, typed and frozen, and how a run folder's config.json is read.

A run folder holds ``config.json``: ``RunConfig.as_json()``. A rerun into the same folder resumes
only when its config equals the folder's; ``differences`` names the fields that differ. Fields
added since older folders were written take the behaviour those runs had (``scene`` D, the
default searched scenes, test phrasings), and so do search options added since (their defaults
are the old behaviour), so older folders still resume. ``data_identity`` (the data set's content:
its splits' manifests, which hold a digest of every recording's frames) is the exception: a folder
written before it existed has none, takes the identity of the data set it is resumed on, and is
refused from then on where the content of a split it reads differs (a data set rebuilt on another
machine can differ: see ``read_splits`` and ``same_data``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from typing import Any


def _plain(x: Any) -> Any:
    """JSON's view of a value (tuples become lists), for comparing with what a file holds."""
    return json.loads(json.dumps(x, default=str))


@dataclass(frozen=True)
class RunConfig:
    segmenter: str
    segmenter_identity: dict
    protocol: str
    episodes_arg: int
    max_steps: int
    search: str
    search_config: dict
    seed: int
    routing: str
    data: str
    tasks: tuple[str, ...] | None = None
    scene: str = "D"
    search_scenes: tuple[str, ...] | None = None
    search_live_scene: bool = False
    instructions: str = "test"
    shift: dict | None = None  # sim.shift_spec.Shift.identity() of the live cameras' shift; None: clean
    policy: str = "search"  # a registered policy kind (policy.policies)
    policy_identity: dict | None = None  # lcbc: policy.lcbc.policy.weights_identity and the execution
    env: str = "calvin-like"  # policy.factory.ENVS
    data_identity: dict | None = None  # data_identity(): the searched and the start-state splits' content

    def __post_init__(self) -> None:
        for name in ("tasks", "search_scenes"):
            v = getattr(self, name)
            if v is not None and not isinstance(v, tuple):
                object.__setattr__(self, name, tuple(v))

    def as_json(self) -> dict[str, Any]:
        d = asdict(self)
        for name in ("tasks", "search_scenes"):
            if d[name] is not None:
                d[name] = list(d[name])
        return _plain(d)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "RunConfig":
        from policy.config import SearchConfig

        names = {f.name for f in fields(cls)}
        known = {k: v for k, v in d.items() if k in names}
        # search options added since: their defaults are the old behaviour
        if isinstance(known.get("search_config"), dict) and known["search_config"]:
            known["search_config"] = {**SearchConfig().as_dict(), **known["search_config"]}
        required = {"segmenter", "segmenter_identity", "protocol", "episodes_arg", "max_steps", "search",
                    "search_config", "seed", "routing", "data"}
        absent = sorted(required - set(known))
        if absent:
            raise ValueError(f"not a policy.eval config (missing {', '.join(absent)})")
        return cls(**known)  # keys this version does not know are not settings of the run

    def differences(self, other: "RunConfig") -> list[str]:
        """The fields whose values differ (as JSON sees them), sorted; [] for the same run. A side
        without ``data_identity`` (an older folder, or a config made before the data set exists)
        does not differ on it."""
        a, b = self.as_json(), other.as_json()
        if a.get("data_identity") is None or b.get("data_identity") is None:
            a.pop("data_identity", None), b.pop("data_identity", None)
        return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def read_splits(protocol: str, learned: bool) -> tuple[str, ...]:
    """The data set's splits a run reads. The search policy searches the training split's windows;
    the tasks protocol starts from demonstrations of the live scene (the validation split for D, a
    held-out training scene's in training/). The neutral and chains protocols start from symbolic
    states, so a learned policy (its weights are part of its identity) reads no split there."""
    splits = set() if learned else {"training"}
    if protocol == "tasks":
        splits |= {"training", "validation"}
    return tuple(s for s in ("training", "validation") if s in splits)


def data_identity(data, splits: tuple[str, ...] = ("training", "validation")) -> dict:
    """What identifies a data set's content for a run: the content of each split it reads (see
    ``read_splits``), by policy.index.split_identity."""
    from pathlib import Path

    from policy.index import split_identity

    return {split: split_identity(Path(data) / split) for split in splits}


def data_build(data) -> str | None:
    """A data set's build as the reports name it: the first 8 hex digits of its training split's
    manifest; None when it has no training split (not built)."""
    from pathlib import Path

    if not (Path(data) / "training").is_dir():
        return None
    m = (data_identity(data, ("training",)).get("training") or {}).get("manifest")
    return m[:8] if m else None


def same_data(a: dict, b: dict) -> bool | None:
    """Whether two run configs (JSON) were made on the same data set content, on the splits both
    read (a learned policy's neutral run reads none, so it pairs with a search run of any build);
    None when either predates ``data_identity`` (unknown)."""
    ia, ib = a.get("data_identity"), b.get("data_identity")
    if ia is None or ib is None:
        return None
    shared = set(ia) & set(ib)
    return all(_plain(ia[k]) == _plain(ib[k]) for k in shared)
