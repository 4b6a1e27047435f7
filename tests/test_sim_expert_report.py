"""sim.demos.expert_report: rows resume (a cut line is redone), the summary counts what it should, the
report names the cells below the goal, hand-written notes survive a rewrite, and bad input is named."""

from __future__ import annotations

import json

import pytest

from sim.demos import expert_report as er
from sim.tasks import TASKS


def _row(scene: str, focus: str, rep: int, ok: bool = True, why: str = "", replay: bool = True) -> dict:
    return {"key": f"{scene}-{focus}-{rep}", "scene": scene, "focus": focus, "rep": rep, "seconds": 1.5,
            "attempts": [[focus, ok, why]],
            "windows": [{"task": focus, "length": 40 + rep, "replay_relative": replay, "replay_absolute": True}]
            if ok else []}


def test_load_rows_drops_a_line_cut_by_a_kill(tmp_path):
    path = tmp_path / "rows.jsonl"
    path.write_text(json.dumps(_row("A", TASKS[0], 0)) + "\n" + '{"key": "A-x-1", "sce')
    assert [r["key"] for r in er.load_rows(path)] == [f"A-{TASKS[0]}-0"]
    assert er.load_rows(tmp_path / "none.jsonl") == []


def test_summary_and_report_count_attempts_dead_ends_and_replays():
    t0, t1 = TASKS[0], TASKS[1]
    rows = [_row("A", t0, r) for r in range(19)] + [_row("A", t0, 19, ok=False, why="missed grasp")]
    rows += [_row("A", t1, 0), _row("A", t1, 1, replay=False), _row("A", t1, 2, ok=False, why="no start state")]
    s = er.summarise(rows, ["A"])
    assert s["attempts"][(t0, "A")] == [19, 20] and s["attempts"][(t1, "A")] == [2, 2]
    assert s["dead_ends"][(t1, "A")] == 1  # never attempted: not counted as a failure
    assert s["replay"][t1] == [1, 2, 2]
    text = er.report(s, "python -m sim.demos.expert_report --scenes A", None, 60.0)
    assert f"| {t0} | 19/20 |" in text  # 95 %: at the goal, not flagged
    assert "All attempts: 21/22 (95.5%)." in text
    assert f"{t1} in A x1" in text and "relative: 20/21 (95.2%)" in text
    worse = er.summarise(rows + [_row("A", t0, 20, ok=False, why="missed grasp")], ["A"])
    assert f"- {t0} in A: 19/21 (missed grasp x2)" in er.report(worse, "cmd", None, 60.0)


def test_main_reports_finished_rows_without_rerunning_and_keeps_notes(tmp_path):
    work, out = tmp_path / "work", tmp_path / "experts.md"
    work.mkdir()
    (work / "rows_seed0.jsonl").write_text("".join(json.dumps(_row("A", t, 0)) + "\n" for t in TASKS))
    out.write_text("old report\n\n" + er.NOTES + "\nmy note\n")
    timed = tmp_path / "summary.json"
    timed.write_text(json.dumps({"seconds": 1152.0, "workers": 2, "command": "python -m sim.demos.collect",
                                 "frames": 9}))
    argv = ["--scenes", "A", "--attempts", "1", "--work", str(work), "--out", str(out), "--timed", str(timed)]
    assert er.main(argv) == 0  # every recording is done: nothing is simulated
    text = out.read_text()
    assert text.startswith("# Scripted experts") and "old report" not in text
    assert text.rstrip().endswith("my note") and text.count(er.NOTES) == 1
    assert "Every task meets the goal in every scene." in text and "**19.2 minutes** with 2 workers" in text
    assert (tmp_path / "experts_replay.png").is_file()
    js = json.loads((tmp_path / "experts.json").read_text())  # the same numbers, as JSON
    assert js["cells"][TASKS[0]]["A"] == {"successes": 1, "attempts": 1, "reasons": {}}
    assert js["replay"][TASKS[0]] == {"relative": 1, "absolute": 1, "windows": 1}
    assert js["timed_build"]["seconds"] == 1152.0 and js["command"].startswith("python -m sim.demos.expert_report")
    assert js["window_lengths"][TASKS[0]]["A"] == {"n": 1, "median": 40.0, "max": 40}


def test_bad_input_is_named_before_any_work(tmp_path, capsys):
    base = ["--work", str(tmp_path / "w"), "--out", str(tmp_path / "o.md")]
    with pytest.raises(SystemExit):
        er.main([*base, "--timed", str(tmp_path / "missing.json")])
    assert "--timed" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text(json.dumps({"seconds": 1}))
    with pytest.raises(SystemExit):
        er.main([*base, "--timed", str(tmp_path / "bad.json")])
    assert "has workers, command, frames; this one has not" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        er.main([*base, "--scenes", "A,Q"])
    assert "Q" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        er.main([*base, "--env", "mujoco"])
    assert "--env 'mujoco': choose one of calvin-like, calvin" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        er.main([*base, "--attempts", "0"])
    assert "--attempts must be >= 1, got 0" in capsys.readouterr().err
    assert not (tmp_path / "w").exists() and not (tmp_path / "o.md").exists()
