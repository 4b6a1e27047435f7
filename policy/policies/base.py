"""What a policy kind declares so that eval, validate, compare and the reports run it without knowing it.

A kind (``search``, ``lcbc``, or one a user registers) is a ``PolicyKind``: its name, the options
of ``policy.eval_config.EvalConfig`` it reads (any other option set off its default is refused by
name), and ``parse``, which validates those options once and returns a ``PolicySetup``. The setup
says what a run folder records of it (``record``), which data-set splits it reads, its label in
tables, how a default run folder is named, what it prepares in the main process before any episode
runs (``prepare``: the search policy builds its mask index) and how a worker builds the
``policy.base.Policy`` from that (``make``). Everything a setup holds is picklable, so it travels to
worker processes and Ray actors as it is.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar


@dataclass(frozen=True)
class Prepared:
    """What ``PolicySetup.prepare`` made in the main process for the workers (picklable)."""

    scenes: tuple[str, ...]  # the scenes whose data the policy uses (searched, or trained on)
    description: str  # one line for the run's log
    payload: dict[str, Any] = field(default_factory=dict)  # what ``make`` needs (e.g. the index folder)


class PolicySetup(ABC):
    """One kind's parsed, validated options for a run."""

    kind: ClassVar[str]
    #: the splits of the data set the policy itself reads (the protocol adds its own)
    own_splits: ClassVar[tuple[str, ...]] = ()
    #: whether the live cameras' masks come from a segmenter the env must know of (the oracle renders truth)
    segmenter: Any = None

    @abstractmethod
    def record(self) -> dict[str, Any]:
        """The run config's fields of this policy: segmenter, segmenter_identity, search, search_config,
        policy_identity (policy.run_config.RunConfig)."""

    @abstractmethod
    def label(self) -> str:
        """Its row label in tables and progress bars."""

    @abstractmethod
    def folder_parts(self) -> tuple[str, str]:
        """(who, how) of a default run folder name: ``runs/eval/<who>-<protocol>-<how>-seed<seed>``."""

    def check_live_scene(self, scene: str, allow_live: bool) -> None:
        """A ValueError when running in ``scene`` would not be zero-shot (its data holds the scene)."""

    def check_search_scenes(self, search_scenes) -> None:
        """A ValueError when the policy cannot take a searched-scene list."""

    @abstractmethod
    def prepare(self, cfg, data, *, scene: str, tasks, search_scenes, todo: bool) -> Prepared:
        """Main process, before any episode: what the workers need (``tasks``: the routed tasks the run
        needs, None for all; ``todo``: whether any episode is left to run)."""

    @abstractmethod
    def make(self, prepared: Prepared, *, scene: str, search_scenes, search_live: bool):
        """In a worker: the policy.base.Policy for the live ``scene``."""


class PolicyKind(ABC):
    """A registered policy: ``name``, the EvalConfig ``options`` it reads, ``parse``."""

    name: ClassVar[str]
    #: EvalConfig fields this kind reads, with what each means for it
    options: ClassVar[dict[str, str]] = {}
    #: a learned policy's data are its weights: it reads no split for the neutral and chains protocols
    learned: ClassVar[bool] = False

    @abstractmethod
    def parse(self, cfg) -> PolicySetup:
        """Validate this kind's options of ``cfg`` (a ValueError names the bad value and the choices)."""

    def build(self, *, scene: str, search_live: bool = False, **objects):
        """The policy.base.Policy from Python objects (``policy.factory.make_policy``: benchmarks and
        notebooks that hold an index or weights already). A kind that is only run through configs
        need not offer it."""
        raise TypeError(f"policy {self.name!r} is built through policy.runner.run_eval only, not make_policy")
