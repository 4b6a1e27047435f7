"""policy.tools.calvin_report: calvin_env's runs on the shared subset, the look-alike's beside them."""

from __future__ import annotations

import json

from policy.tools.calvin_report import beside_folders, main, report, run_folders, segmenters_section
from sim.tasks import TASKS
from tests.cli_helpers import exit_code


def _run(folder, segmenter, protocol, n, rows, *, env=None, tasks=None, data="/data", manifest=None, **extra):
    folder.mkdir(parents=True)
    cfg = {"segmenter": segmenter, "protocol": protocol, "episodes_arg": n, "tasks": tasks, "max_steps": 360,
           "search": "ours", "seed": 1, "routing": "router", "data": data, "scene": "D", **extra}
    if env:
        cfg["env"] = env
    if manifest:
        cfg["data_identity"] = {"training": {"manifest": manifest}}
    (folder / "config.json").write_text(json.dumps(cfg))
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return folder


def _row(i, success, task=None, completed=None):
    return {"id": i, "success": success, "completed": int(success) if completed is None else completed,
            "tasks": [task] if task else None}


def _experts(path):
    cells = {"open_drawer": {s: {"successes": 10, "attempts": 10} for s in "ABCD"},
             "push_into_drawer": {**{s: {"successes": 10, "attempts": 10} for s in "ABC"},
                                  "D": {"successes": 8, "attempts": 10}}}
    path.write_text(json.dumps({"command": "python -m sim.demos.expert_report --env calvin", "scenes": list("ABCD"),
                                "goal_success": 0.9, "cells": cells,
                                "dead_ends": [{"task": "lift_pink_block_slider", "scene": "D", "recordings": 10}]}))
    return path


def test_report_sets_calvin_runs_beside_the_look_alike_on_the_same_subset(tmp_path):
    cal, look = tmp_path / "calvin", tmp_path / "eval"
    two = [t for t in TASKS if t != "lift_pink_block_slider"][:2]
    # calvin_env: 2 tasks x 3 rollouts, neutral 4 episodes (subset 2 per task, 3 neutral)
    _run(cal / "oracle-tasks", "oracle", "tasks", 3, [_row(i, i % 3 != 2, two[i // 3]) for i in range(6)],
         env="calvin", tasks=two, data="/cal")
    _run(cal / "hsv-tasks", "hsv:params=x.json", "tasks", 3, [_row(i, i == 0, two[i // 3]) for i in range(6)],
         env="calvin", tasks=two, data="/cal")
    nodemo = {"failure": "subtask 1 (lift_pink_block_slider): the index has no demonstration",
              "routed": ["lift_pink_block_slider"], "failure_kind": "no demonstration",
              "tasks": ["lift_pink_block_slider"]}
    _run(cal / "oracle-neutral", "oracle", "neutral", 4, [_row(0, True), {**_row(1, False), **nodemo}, _row(2, True),
                                                          {**_row(3, False), **nodemo}], env="calvin", data="/cal")
    # look-alike: all 34 tasks x 2 rollouts (ids t*2+j); only the calvin tasks' rollouts count
    rows = [_row(t * 2 + j, TASKS[t] in two, TASKS[t]) for t in range(len(TASKS)) for j in range(2)]
    _run(look / "hsv-tasks-ours-seed1", "hsv", "tasks", 2, rows, manifest="e5d0140a" + "0" * 32)
    _run(look / "hsv-neutral-small", "hsv", "neutral", 2, [_row(0, True), _row(1, True)])  # smaller than the subset
    _run(look / "fastsam-tasks", "fastsam", "tasks", 2, rows)  # no calvin_env run of fastsam: not beside
    assert [f.name for f in run_folders(cal, "calvin")] == ["hsv-tasks", "oracle-neutral", "oracle-tasks"]
    subset = {"tasks": 2, "neutral": 3}
    assert [f.name for f in beside_folders(run_folders(cal, "calvin"), look, subset)] == ["hsv-tasks-ours-seed1"]
    out = tmp_path / "calvin.md"
    res = report(cal, [tmp_path / "nowhere", look], _experts(tmp_path / "experts.json"), subset, out, "cmd")
    by = {(s["segmenter"], s["protocol"]): s for s in res["calvin"]}
    assert by[("oracle", "tasks")]["episodes"] == 4 and by[("oracle", "tasks")]["success_rate"] == 1.0
    assert by[("hsv:params=x.json", "tasks")]["success_rate"] == 0.25
    assert by[("oracle", "neutral")]["episodes"] == 3
    (pair,) = [p for p in res["pairs"] if p["protocol"] == "tasks"]
    assert pair["paired"] == 4 and {pair["only_a"], pair["only_b"]} == {0, 3}
    (look_hsv,) = res["beside"]
    assert look_hsv["episodes"] == 4 and look_hsv["planned"] == 4 and look_hsv["success_rate"] == 1.0
    text = out.read_text()
    assert "| A | 20/20 (100.0 %) | 2 | none |" in text and "push_into_drawer 8/10" in text
    assert "lift_pink_block_slider in D x10" in text and "beside, not paired" in text
    # of the subset's 3 neutral episodes one ends at a task with no demonstration (the 4th is outside it)
    assert ("`oracle-neutral`: 1 of 3 episodes end at a subtask with no demonstration to follow "
            "(lift_pink_block_slider x1)") in text
    assert "`hsv-tasks-ours-seed1` (data build e5d0140a)" in text and look_hsv["build"] == "e5d0140a"
    assert out.with_suffix(".png").is_file() and json.loads(out.with_suffix(".json").read_text())["beside"]


def test_beside_prefers_the_default_builds_run_and_reads_a_null_shift_as_clean(tmp_path, monkeypatch):
    cal, look = tmp_path / "calvin", tmp_path / "looks"
    _run(cal / "oracle-neutral", "oracle", "neutral", 3, [_row(i, True) for i in range(3)], env="calvin", data="/cal")
    _run(cal / "hsv-neutral", "hsv:params=x.json", "neutral", 3, [_row(i, False) for i in range(3)], env="calvin",
         data="/cal")
    old, new = "691e493f" + "0" * 32, "e5d0140a" + "0" * 32
    # hsv: a larger run on the old build and a subset-sized one on the default build (shift recorded as null)
    _run(look / "eval" / "hsv-big-old", "hsv", "neutral", 5, [_row(i, True) for i in range(5)], manifest=old)
    _run(look / "x1" / "hsv-new", "hsv", "neutral", 3, [_row(i, i < 2) for i in range(3)], manifest=new, shift=None)
    _run(look / "x1" / "hsv-new-shifted", "hsv", "neutral", 3, [_row(i, True) for i in range(3)], manifest=new,
         shift="noise")  # under a shift: never beside
    # oracle only on the old build: beside too, though hsv's is on another build (not paired with each other)
    _run(look / "eval" / "oracle-old", "oracle", "neutral", 3, [_row(i, True) for i in range(3)], manifest=old)
    roots, subset = [look / "eval", look / "x1"], {"neutral": 3}
    calvin = run_folders(cal, "calvin")
    assert [f.name for f in beside_folders(calvin, roots, subset)] == ["hsv-big-old", "oracle-old"]
    assert [f.name for f in beside_folders(calvin, roots, subset, prefer="e5d0140a")] == ["oracle-old", "hsv-new"]
    monkeypatch.setattr("policy.tools.calvin_report.current_build", lambda: "e5d0140a")  # the default data set's
    res = report(cal, roots, tmp_path / "none.json", subset, tmp_path / "calvin.md", "cmd")
    by = {s["segmenter"]: s for s in res["beside"]}
    assert by["oracle"]["build"] == "691e493f" and by["oracle"]["success_rate"] == 1.0
    assert by["hsv"]["run"] == "hsv-new" and by["hsv"]["build"] == "e5d0140a" and by["hsv"]["episodes"] == 3


def test_report_without_runs_says_what_to_run_and_bad_subset_is_an_error(tmp_path, capsys):
    out = tmp_path / "calvin.md"
    assert main(["--runs", str(tmp_path / "none"), "--experts", str(_experts(tmp_path / "e.json")),
                 "--out", str(out)]) == 0
    assert "python -m policy.experiment run results/experiments/calvin.toml" in out.read_text()
    assert exit_code(main, ["--subset", "walks=3", "--out", str(out)]) == 2
    assert "unknown protocol 'walks'" in capsys.readouterr().err


def _bench(folder, label, block_iou, other_iou, ms, privileged=False):
    view = lambda: {**{o: {"iou": block_iou} for o in ("red_block", "blue_block", "pink_block")},  # noqa: E731
                    "button": {"iou": other_iou}, "switch": {"iou": None}}
    folder.mkdir(exist_ok=True)
    (folder / f"{label}.json").write_text(json.dumps({
        "label": label, "privileged": privileged, "command": "python -m segmenters.tools.bench --states demos",
        "scores": {"A": {}, "A-C": {"static": view(), "gripper": view()}},
        "ms_per_image": {"static": ms, "gripper": ms}}))


def test_segmenters_section_reads_the_mask_benchmark_and_says_why_learned_ones_have_no_run(tmp_path):
    folder = tmp_path / "calvin_segmenters"
    assert "No mask benchmark" in segmenters_section(folder, 1000)[0]  # says the command to run
    _bench(folder, "hsv", 1.0, 0.9, 0.5)
    _bench(folder, "oracle (privileged)", 1.0, 1.0, 0.01, privileged=True)
    _bench(folder, "grounded", 0.9, 0.1, 18.0)
    _bench(folder, "fastsam", 0.8, 0.0, 90.0)
    text = "\n".join(segmenters_section(folder, 100_000))
    assert "| grounded | 0.90 / 0.90 | 0.10 / 0.10 | 18.0 / 18.0 |" in text
    assert "| hsv | 1.00 / 1.00 | 0.90 / 0.90 | 0.5 / 0.5 |" in text
    # no run in D: each one's time per step and its index (100000 frames x 36 ms = 1.0 h, x 180 ms = 5.0 h)
    assert "No run in D for fastsam, grounded:" in text and "(fastsam 180 ms, grounded 36 ms as measured" in text
    assert "(about 5.0 h, 1.0 h on one core)" in text
    assert "find calvin_env's blocks (IoU at least 0.7 in both views) but mostly miss" in text
    text = "\n".join(segmenters_section(folder, 100_000, {"grounded": ["tasks"], "oracle": ["tasks", "neutral"]}))
    assert ("grounded ran in D on tasks (below)" in text
            and "No run in D for fastsam (nor for the protocols not named)" in text)
    assert "(fastsam 180 ms as measured here" in text
    _bench(folder, "grounded", 0.9, 0.6, 18.0)  # finds the other objects too: no such sentence
    assert "mostly miss" not in "\n".join(segmenters_section(folder, 100_000))
    # without learned rows nothing is said about them
    for f in folder.glob("*.json"):
        if f.stem in ("grounded", "fastsam"):
            f.unlink()
    assert "no run" not in "\n".join(segmenters_section(folder, 100_000))


def test_a_data_set_still_being_recorded_gives_no_frame_count(tmp_path, monkeypatch):
    """The report's frame count (and its data record) comes only from a complete data set."""
    import sim.demos.collect as collect
    from policy.tools.calvin_report import frames_of

    (tmp_path / "training").mkdir()
    for i in range(3):
        (tmp_path / "training" / f"episode_{i:07d}.npz").write_bytes(b"")
    monkeypatch.setattr(collect, "is_complete", lambda out: False)
    assert frames_of(tmp_path) is None
    monkeypatch.setattr(collect, "is_complete", lambda out: True)
    assert frames_of(tmp_path) == 3
    monkeypatch.setattr(collect, "is_complete", lambda out: None)  # not ours: a real CALVIN folder
    assert frames_of(tmp_path) == 3


def test_the_report_reads_a_data_set_only_when_the_kept_runs_searched_it(tmp_path, monkeypatch):
    import json

    import policy.run_config as rc
    from policy.tools.calvin_report import _same_data_as_runs

    runs, data = tmp_path / "runs", tmp_path / "data"
    (runs / "r").mkdir(parents=True)
    (data / "training").mkdir(parents=True)
    assert _same_data_as_runs(runs, data)  # no run names its data: older runs
    (runs / "r" / "config.json").write_text(json.dumps({"data_identity": {"training": {"manifest": "aaa"}}}))
    monkeypatch.setattr(rc, "data_identity", lambda d, splits: {"training": {"manifest": "aaa"}})
    assert _same_data_as_runs(runs, data)
    monkeypatch.setattr(rc, "data_identity", lambda d, splits: {"training": {"manifest": "bbb"}})
    assert not _same_data_as_runs(runs, data)  # a data set recorded since: its frames are not the runs'
