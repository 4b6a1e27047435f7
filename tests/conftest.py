"""Shared fixtures: simulator worlds are built once per test module (about 0.1 s each)."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def world_d():
    from sim.world import DeskWorld

    w = DeskWorld("D")
    yield w
    w.close()


@pytest.fixture
def rng():
    return np.random.default_rng(0)
