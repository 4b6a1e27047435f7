"""Settings of the search policy, with the paper's defaults and a ``full`` preset."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

BLOCK_MATCHES = ("size", "colour")


@dataclass(frozen=True)
class SearchConfig:
    """How the policy searches, tracks and switches (defaults: the paper and its authors' code).

    fraction       share of each (task, scene)'s demonstration windows searched (at least one each);
                   the paper took 8 % of CALVIN's data, its code 20 %; 1.0 searches all of them
    stride         frames searched per window: offsets 0, stride, 2 stride, ... (the paper: 4)
    max_offset     last offset searched in a window (the paper: 64, its window length)
    alpha          weight of the gripper view in the similarity (the paper: 0.9)
    threshold      re-search when the std of the last two tracking scores reaches this (0.03)
    threshold_low  the threshold while both recent scores are below ``low_score`` (0.003)
    low_score      "the gripper sees nothing" level of the tracking score (0.2)
    relative_score relative actions once the live gripper mask is non-empty and the score reaches this (0.3)
    block_match    across scenes, match blocks by "size" (the authors' code) or by "colour"
    hold_grasp     keep the gripper closed across a switch while it holds something (proprioception:
                   gripper width and last command in robot_obs), until the new trajectory closes it
    seed           picks the searched subset of windows

    Beyond the paper (off in ``paper`` and ``full``, on in ``ours`` and ``ours_dev``; each measured):
    switch_margin  switch only when the best match beats the tracking score by this much (0: the paper)
    lost_search    also search while the last two tracking scores are both 0 (the trajectory is lost;
                   the paper's std rule never fires then, and the policy replays blindly)
    min_remaining  search only frames with at least this many frames of their window after them (a match
                   at a demonstration's very end leaves nothing to copy, and ends in a loop of re-matches)
    give_up        end the subtask as failed after this many exhaustion searches in a row that match the
                   same frame again (the authors' code gave up this way; 0: never)
    sticky_relative once the policy has acted with relative actions in a subtask, never return to
                   absolute ones (an absolute target copied from another scene's demonstration can
                   pull the hand away from the object it already sees)

    Candidate mechanisms (off in every preset; each measured on A-C against ``ours``, issue 58):
    min_dwell      after a switch, no search for this many steps unless the trajectory runs out of
                   actions (hysteresis against thrashing between near-equal matches; 0: off)
    flat_search    search when the last this-many tracking scores all lie below ``low_score`` within
                   ``threshold`` of each other (a flat, low score never moves the std rule; 0: off)
    gripper_match  search only frames whose demonstration gripper (its last command) is open / closed
                   as the live gripper's last command is (proprioception); all frames when none match
    """

    fraction: float = 0.2
    stride: int = 4
    max_offset: int = 64
    alpha: float = 0.9
    threshold: float = 0.03
    threshold_low: float = 0.003
    low_score: float = 0.2
    relative_score: float = 0.3
    block_match: str = "size"
    hold_grasp: bool = True
    seed: int = 0
    switch_margin: float = 0.0
    lost_search: bool = False
    sticky_relative: bool = False
    min_remaining: int = 0
    give_up: int = 0
    min_dwell: int = 0
    flat_search: int = 0
    gripper_match: bool = False

    def __post_init__(self) -> None:
        if not 0.0 < self.fraction <= 1.0:
            raise ValueError(f"fraction={self.fraction} must be in (0, 1]")
        if self.stride < 1:
            raise ValueError(f"stride={self.stride} must be >= 1")
        if self.max_offset < 0:
            raise ValueError(f"max_offset={self.max_offset} must be >= 0")
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha={self.alpha} must be in [0, 1]")
        if self.min_remaining < 0 or self.give_up < 0:
            raise ValueError(f"min_remaining={self.min_remaining} and give_up={self.give_up} must be >= 0")
        if self.min_dwell < 0 or self.flat_search < 0:
            raise ValueError(f"min_dwell={self.min_dwell} and flat_search={self.flat_search} must be >= 0")
        if self.flat_search == 1:
            raise ValueError("flat_search=1 is a search on every low score; give 0 (off) or at least 2 steps")
        if self.block_match not in BLOCK_MATCHES:
            raise ValueError(f"unknown block_match {self.block_match!r}; choose one of: {', '.join(BLOCK_MATCHES)}")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def with_options(self, **options: Any) -> "SearchConfig":
        names = {f.name: f.type for f in fields(self)}
        bad = sorted(set(options) - set(names))
        if bad:
            raise ValueError(f"unknown search option(s) {bad}; valid: {', '.join(names)}")
        return replace(self, **options)


PRESETS: dict[str, SearchConfig] = {
    # the authors' code: 20 % of the windows, every 4th frame up to offset 64
    "paper": SearchConfig(),
    # all windows, every frame
    "full": SearchConfig(fraction=1.0, stride=1, max_offset=10_000),
    # full, with a switch margin, a search when tracking is lost, no matches at a window's very end and
    # giving up when stuck: the values first picked by looking at scene D rollouts (development; the seed-0
    # D rows of results/README.md ran with them, as `ours`). Kept as the base of the validation sweep.
    "ours_dev": SearchConfig(fraction=1.0, stride=1, max_offset=10_000, switch_margin=0.05, lost_search=True,
                             min_remaining=8, give_up=3),
    # ours_dev with every field re-chosen on A-C alone (leave one scene out, seed 0; results/validation.md):
    # switch_margin 0.05 -> 0.1, min_remaining 8 -> 16, give_up 3 -> 0, relative_score 0.3 -> 0.2,
    # low_score 0.2 -> 0.1, threshold_low 0.003 -> 0.01; lost_search, alpha, threshold, block_match and
    # sticky_relative kept
    "ours": SearchConfig(fraction=1.0, stride=1, max_offset=10_000, switch_margin=0.1, lost_search=True,
                         min_remaining=16, give_up=0, relative_score=0.2, low_score=0.1, threshold_low=0.01),
}


def parse_search(spec: str) -> SearchConfig:
    """``paper``, ``full``, ``ours``, ``ours_dev``, or one of them with options:
    ``full:alpha=0.99,block_match=colour``."""
    from sim.specs import parse_bool, parse_spec

    name, given = parse_spec(spec, "search preset")
    if name not in PRESETS:
        raise ValueError(f"unknown search preset {name!r}; choose one of: {', '.join(PRESETS)}")
    base = PRESETS[name]
    options: dict[str, Any] = {}
    types = {f.name: f.type for f in fields(SearchConfig)}
    for key, value in given.items():
        if key not in types:
            raise ValueError(f"bad search option '{key}={value}'; give key=value with a key from: {', '.join(types)}")
        default = getattr(base, key)
        if isinstance(default, bool):
            options[key] = parse_bool(value, f"search option {key}")
        elif isinstance(default, (int, float)):
            try:
                options[key] = type(default)(value)
            except ValueError as e:
                raise ValueError(f"search option {key}={value!r} must be a {type(default).__name__}") from e
        else:
            options[key] = value
    return base.with_options(**options)


def search_label(spec: str | None, recorded: dict[str, Any] | None) -> str | None:
    """The name of the search a run had, from the spec it was given and the values it recorded: the
    spec while its preset still holds those values, else the same options on the preset that does
    (a run of ``ours`` made before the validated values is ``ours_dev``), else the spec marked
    ``(earlier values)``. Fields a run predates take their defaults."""
    if not spec or not recorded:
        return spec
    name, sep, rest = spec.partition(":")

    def holds(candidate: str) -> bool:
        try:
            cfg = parse_search(candidate).as_dict()
        except ValueError:
            return False
        return all(cfg.get(k) == v for k, v in recorded.items())

    if holds(spec):
        return spec
    for other in PRESETS:
        if other != name and holds(other + sep + rest):
            return other + sep + rest
    return f"{spec} (earlier values)"
