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


@pytest.fixture(scope="session")
def instructions():
    from sim.demos import collect

    return collect.load_instructions(collect.default_instructions_path(), collect.PRESETS["default"]["tasks"])


@pytest.fixture(scope="session")
def tiny(tmp_path_factory, instructions):
    """The tiny data-set preset, generated once per test run: scene A for training, D for validation."""
    from sim.demos import collect

    out = tmp_path_factory.mktemp("data") / "tiny"
    settings = collect.Settings(seed=0, instructions="test", **collect.PRESETS["tiny"])
    summary = collect.collect(out, settings, workers=1, instructions=instructions, embed=True)
    return out, summary


@pytest.fixture(scope="session")
def calvin_tiny(tmp_path_factory):
    """The tiny preset recorded in calvin_env (open_drawer and turn_on_led, once each in A and in D), made
    once per test run; skipped, saying why, without calvin_env."""
    from sim.calvin import calvin_missing

    if calvin_missing():
        pytest.skip(f"calvin_env unavailable: {calvin_missing()}")
    from sim.demos.collect import main

    out = tmp_path_factory.mktemp("calvin_tiny") / "data"
    assert main(["--env", "calvin", "--out", str(out), "--preset", "tiny", "--workers", "1", "--no-embed"]) == 0
    return out
