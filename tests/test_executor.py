"""sim.executor: local processes and Ray give the same results, for policy.eval and sim.demos.collect."""

from __future__ import annotations

import json

import numpy as np
import pytest

from policy.protocols import TIMING_FIELDS

from sim.executor import check_executor, parallel_map
from policy import run_folder as rf


def _square(x: int) -> int:
    return x * x


_state: dict = {}


def _init(offset: int) -> None:
    _state["offset"] = offset


def _shifted(x: int) -> int:
    return x + _state["offset"]


def test_local_executor_in_process_and_in_a_pool():
    jobs = list(range(7))
    assert list(parallel_map(_square, jobs, workers=1)) == [x * x for x in jobs]
    assert list(parallel_map(_square, jobs, workers=2, ordered=True)) == [x * x for x in jobs]
    assert sorted(parallel_map(_shifted, jobs, workers=2, initializer=_init, initargs=(10,))) == [x + 10 for x in jobs]
    assert list(parallel_map(_square, [], workers=2)) == []


@pytest.mark.parametrize("name, address, message", [
    ("dask", None, "unknown executor 'dask'; choose one of: local, ray"),
    ("local", "auto", "needs --executor ray"),
])
def test_bad_executor_settings_are_clear_errors(name, address, message):
    with pytest.raises(ValueError, match=message):
        check_executor(name, address)
    with pytest.raises(ValueError, match="workers must be >= 1"):
        list(parallel_map(_square, [1], workers=0))


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    import logging

    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_ray_map_matches_local(local_ray):
    jobs = list(range(9))
    assert list(parallel_map(_shifted, jobs, workers=2, executor="ray", initializer=_init, initargs=(3,),
                             ordered=True)) == [x + 3 for x in jobs]
    assert local_ray.is_initialized()  # a Ray the caller started is left running


def _rows(path):
    rows = {r["id"]: r for r in map(json.loads, path.read_text().splitlines())}
    for r in rows.values():
        for k in TIMING_FIELDS:
            r.pop(k, None)
    return rows


@pytest.mark.slow
def test_eval_on_ray_gives_the_local_per_episode_results(tiny, tmp_path, monkeypatch, local_ray):
    from policy import eval as ev

    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    common = ["--segmenter", "hsv", "--data", str(root), "--tasks", "open_drawer,turn_on_led", "--episodes", "1",
              "--max-steps", "25", "--routing", "task", "--search", "ours"]
    assert ev.main([*common, "--out", str(tmp_path / "local"), "--workers", "1"]) == 0
    assert ev.main([*common, "--out", str(tmp_path / "ray"), "--workers", "2", "--executor", "ray"]) == 0
    local, remote = _rows(tmp_path / "local" / rf.RESULT_FILE), _rows(tmp_path / "ray" / rf.RESULT_FILE)
    assert sorted(local) == [0, 1] and local == remote
    # a run started on one executor resumes on the other: the executor is not a setting of the results
    (tmp_path / "ray" / rf.RESULT_FILE).write_text(
        (tmp_path / "ray" / rf.RESULT_FILE).read_text().splitlines()[0] + "\n")
    assert ev.main([*common, "--out", str(tmp_path / "ray"), "--workers", "1"]) == 0
    assert _rows(tmp_path / "ray" / rf.RESULT_FILE) == local


@pytest.mark.slow
def test_collect_on_ray_writes_the_same_data_set(tmp_path, instructions, local_ray):
    from sim.demos import collect
    from sim.dataset import CalvinSplit

    settings = collect.Settings(seed=0, instructions="test", **{**collect.PRESETS["tiny"], "tasks": ("turn_on_led",),
                                                                  "per_task": 2, "val_per_task": 0})
    collect.collect(tmp_path / "local", settings, workers=1, instructions=instructions, embed=False)
    collect.collect(tmp_path / "ray", settings, workers=2, instructions=instructions, embed=False, executor="ray")
    a, b = CalvinSplit(tmp_path / "local" / "training"), CalvinSplit(tmp_path / "ray" / "training")
    assert [(w.task, w.start, w.end, w.instruction) for w in a.windows] == \
           [(w.task, w.start, w.end, w.instruction) for w in b.windows]
    assert len(a) == len(b) > 0
    assert not (tmp_path / "ray" / "training" / ".staging").exists() or \
        not any((tmp_path / "ray" / "training" / ".staging").iterdir())
    for i in (0, len(a) // 2, len(a) - 1):
        fa, fb = a.frame(i), b.frame(i)
        for k in ("robot_obs", "scene_obs", "actions", "rgb_static", "rgb_gripper"):
            np.testing.assert_array_equal(fa[k], fb[k])


def test_functions_of_a_module_run_with_dash_m_are_sent_as_that_modules_own(monkeypatch):
    """``python -m tests.test_executor`` would make _square ``__main__._square``: it is sent by name."""
    import sys
    import types

    from sim.executor import importable

    fake = types.FunctionType(_square.__code__, {}, "_square")
    fake.__module__, fake.__qualname__ = "__main__", "_square"
    monkeypatch.setattr(sys.modules["__main__"], "__spec__", types.SimpleNamespace(name=__name__), raising=False)
    assert importable(fake) is _square
    assert importable(_shifted) is _shifted  # an importable function is left as it is
    monkeypatch.setattr(sys.modules["__main__"], "__spec__", None, raising=False)  # a script run by path
    assert importable(fake) is fake
