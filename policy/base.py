"""The one Policy interface the protocols drive, and the typed ways a rollout can fail.

A policy is told the routed task, the instruction and the first observation (``reset``), then
asked for one action per step (``act``), which comes with its mode (``"absolute"`` or
``"relative"``, as the environment's mixed action mode takes them). Besides the action, the
protocols read three things of a policy: ``gave_up`` (a reason once the policy has given the
subtask up, else None), ``trace`` (one dict per step, for debugging, plots and videos) and
``stats()`` (counters summed over a rollout). ``policy.search_policy.SearchPolicy`` implements
it; a learned policy implements the same, so protocols and eval never know which one runs.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from enum import Enum
from typing import Any

import numpy as np

MODES = ("absolute", "relative")


class Policy(ABC):
    """reset(task, obs, instruction), then act(obs) -> (action (7,), mode) once per step."""

    #: why the policy gave the current subtask up (the protocol ends it as failed), or None
    gave_up: str | None = None
    #: one record per step of the current subtask
    trace: list[dict[str, Any]]

    @abstractmethod
    def reset(self, task: str, obs: dict[str, np.ndarray], instruction: str = "") -> None:
        """Begin a subtask: ``task`` is the routed task name, ``obs`` the current observation."""

    @abstractmethod
    def act(self, obs: dict[str, np.ndarray]) -> tuple[np.ndarray, str]:
        """The next action (7 numbers: position, orientation, gripper) and its mode."""

    def stats(self) -> dict[str, int]:
        """Counters of the current subtask that a rollout sums (searches, switches, relative steps)."""
        return {}


class NoDemonstration(LookupError):
    """Raised by a policy's ``reset`` when its data set holds no demonstration it could follow for the
    subtask (e.g. no window of the task with a block of the live block's size): the protocol ends the
    subtask as failed, kind ``FailureKind.NO_DEMONSTRATION``, and the run goes on."""


class FailureKind(str, Enum):
    """Why a rollout's subtask failed; stored in each episode row as ``failure_kind``."""

    ROUTING = "routing"            # the router sent the instruction to another task, or rejected it
    PHYSICS = "physics"            # the simulation blew up
    GAVE_UP = "gave up (stuck)"    # the policy gave the subtask up
    INVALID_ACTION = "invalid action"  # the robot refused an action
    TIMEOUT = "timeout"            # not done within the step limit
    NO_DEMONSTRATION = "no demonstration"  # the data set holds none the policy could follow (NoDemonstration)

    @classmethod
    def of_row(cls, row: dict[str, Any]) -> "FailureKind | None":
        """The kind of a row's failure: its ``failure_kind``, or, for rows written before the field
        existed, read off the message as those versions wrote it; None for a success."""
        if not row.get("failure"):
            return None
        j = row["completed"]
        misrouted = j < len(row["routed"]) and row["routed"][j] != row["tasks"][j]
        if misrouted:
            return cls.ROUTING
        if row.get("failure_kind"):
            return cls(row["failure_kind"])
        f = row["failure"]
        return (cls.ROUTING if "not understood" in f else cls.PHYSICS if "physics" in f
                else cls.GAVE_UP if "stuck" in f else cls.INVALID_ACTION if "invalid action" in f else cls.TIMEOUT)
