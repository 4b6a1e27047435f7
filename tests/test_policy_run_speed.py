"""policy.tools.run_speed: whole runs' costs from their summaries, and its section of performance.md."""

from __future__ import annotations

import json

from policy.tools import run_speed
from tests.cli_helpers import exit_code


def _summary(path, wall, steps, episodes=1000, complete=True):
    path.write_text(json.dumps({"protocol": "chains", "segmenter": "hsv", "seed": 0, "episodes": episodes,
                                "complete": complete, "total_steps": steps, "workers": 2, "wall_seconds": wall}))
    return str(path)


def test_costs_per_run_against_the_first_and_the_section_it_writes(tmp_path, capsys):
    a = _summary(tmp_path / "old.json", 7200.0, 400_000)
    b = _summary(tmp_path / "new.json", 1800.0, 200_000, episodes=500, complete=False)
    perf = tmp_path / "performance.md"
    perf.write_text("# Performance\n\nother sections stay\n")
    assert run_speed.main([a, b, "--note", "new=nothing else", "--performance", str(perf)]) == 0
    text = perf.read_text()
    assert "other sections stay" in text and run_speed.BEGIN in text
    new = next(line for line in text.splitlines() if line.startswith("| new |"))
    # 1800 s for 200k steps against 7200 s for 400k: half the time per step; 500 episodes -> 1 h per 1000
    assert "| 500 (partial) |" in new and "| x0.50 |" in new and "| 1.00 |" in new and "nothing else" in new
    assert "| 2.00 |" in next(line for line in text.splitlines() if line.startswith("| old |"))
    # a rerun replaces its section only; a goal for the last run says whether it is met
    assert run_speed.main([a, b, "--performance", str(perf), "--goal-hours", "1.25"]) == 0
    assert "new: 60 minutes per 1000 episodes (goal: at most 75): met." in perf.read_text()
    assert run_speed.main([a, b, "--performance", str(perf), "--goal-hours", "0.5"]) == 0
    assert "(goal: at most 30): not met." in perf.read_text()
    assert perf.read_text().count(run_speed.BEGIN) == 1


def test_bad_input_names_the_value(tmp_path, capsys):
    a = _summary(tmp_path / "old.json", 10.0, 100)
    assert exit_code(run_speed.main, [a, "--note", "nope=x"]) == 2
    assert "--note names run(s) nope not given; the runs: old" in capsys.readouterr().err
    assert exit_code(run_speed.main, [a, "--note", "old"]) == 2
    assert "give RUN=TEXT" in capsys.readouterr().err
    assert exit_code(run_speed.main, [str(tmp_path / "missing")]) == 2
    assert "has no summary.json" in capsys.readouterr().err
    assert exit_code(run_speed.main, [a, "--goal-hours", "0"]) == 2
    assert "--goal-hours must be > 0, got 0.0" in capsys.readouterr().err
