"""Defaults every package shares, defined once (standard library only, so that any layer may read them).

- ``DEFAULT_DATA``: the default demonstration data set (built by ``python -m sim.demos.collect``)
- ``CALVIN_DATA``: the default data set recorded in calvin_env (``--env calvin``)
- ``STEP_LIMIT``: control steps per subtask (CALVIN's 360)
- ``TRAINING_SCENES`` / ``TEST_SCENE``: the scenes searched and trained on, and the zero-shot one
- ``BLOCK_COLORS``: the three blocks, in the order of every state vector (``sim.tasks``)
"""

from __future__ import annotations

from sim.tasks import BLOCK_COLORS

DEFAULT_DATA = "data/calvin_like"
CALVIN_DATA = "data/calvin_env"
STEP_LIMIT = 360
TRAINING_SCENES: tuple[str, ...] = ("A", "B", "C")
TEST_SCENE = "D"
DEVELOPMENT_SEED = 0  # every choice is made on it (and on A-C)
REPORTED_SEED = 1  # scene D's reported runs, never used in development

__all__ = ["BLOCK_COLORS", "CALVIN_DATA", "DEFAULT_DATA", "DEVELOPMENT_SEED", "REPORTED_SEED", "STEP_LIMIT",
           "TEST_SCENE", "TRAINING_SCENES"]
