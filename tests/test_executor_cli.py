"""The commands that offer ``--executor ray``, started as users start them (``python -m ...``).

Run as ``python -m pkg.mod``, a command's worker functions live in ``__main__``; Ray would pickle
them by value, each with its own copy of the module's globals, so an initializer's work would be
lost to the job function (issue: every policy.eval worker raised KeyError 'videos'). These tests
run each command in a subprocess on Ray and on local processes and compare what they wrote.

No Ray is started in this test process (a running one would be joined by the subprocesses).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from policy.protocols import TIMING_FIELDS

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]


def _run(args: list[str], cache: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "SEARCH_POLICY_CACHE": str(cache), "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    proc = subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{' '.join(args)} exited {proc.returncode}:\n{proc.stderr[-4000:]}"
    return proc


def _rows(path: Path) -> dict[int, dict]:
    rows = {r["id"]: r for r in map(json.loads, path.read_text().splitlines())}
    for r in rows.values():
        for k in TIMING_FIELDS:
            r.pop(k, None)
    return rows


def test_policy_eval_on_ray_from_the_command_line_gives_the_local_rows(tiny, tmp_path):
    pytest.importorskip("ray")
    root, _ = tiny
    common = ["-m", "policy.eval", "--segmenter", "hsv", "--data", str(root), "--tasks", "open_drawer,turn_on_led",
              "--episodes", "1", "--max-steps", "25", "--routing", "task", "--search", "ours", "--videos", "1"]
    _run([*common, "--out", str(tmp_path / "local"), "--workers", "1"], tmp_path / "cache")
    _run([*common, "--out", str(tmp_path / "ray"), "--workers", "2", "--executor", "ray"], tmp_path / "cache")
    local, remote = _rows(tmp_path / "local" / "episodes.jsonl"), _rows(tmp_path / "ray" / "episodes.jsonl")
    assert sorted(local) == [0, 1] and remote == local
    # the workers' state reached the job function: the first episode's video and trace were written
    assert (tmp_path / "ray" / "videos" / "episode_00000.gif").is_file()
    assert (tmp_path / "ray" / "traces" / "episode_00000.png").is_file()


def test_sim_collect_on_ray_from_the_command_line_writes_the_local_data_set(tmp_path):
    pytest.importorskip("ray")
    from sim.dataset import CalvinSplit

    common = ["-m", "sim.demos.collect", "--preset", "tiny", "--tasks", "turn_on_led", "--no-embed"]
    _run([*common, "--out", str(tmp_path / "local"), "--workers", "1"], tmp_path / "cache")
    _run([*common, "--out", str(tmp_path / "ray"), "--workers", "2", "--executor", "ray"], tmp_path / "cache")
    for split in ("training", "validation"):
        a, b = CalvinSplit(tmp_path / "local" / split), CalvinSplit(tmp_path / "ray" / split)
        assert [(w.task, w.start, w.end, w.instruction) for w in a.windows] == \
               [(w.task, w.start, w.end, w.instruction) for w in b.windows]
        assert len(a) == len(b) > 0
        for i in (0, len(a) - 1):
            fa, fb = a.frame(i), b.frame(i)
            for k in ("robot_obs", "scene_obs", "actions", "rgb_static", "rgb_gripper"):
                np.testing.assert_array_equal(fa[k], fb[k])
