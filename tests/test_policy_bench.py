"""The two policy benchmarks run end to end on the tiny data set and write their report sections."""

from __future__ import annotations

import json

import pytest


@pytest.mark.slow
def test_search_and_rollout_benchmarks_write_their_sections(tiny, tmp_path, monkeypatch):
    from policy.tools import bench_rollout, bench_search

    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    md = tmp_path / "performance.md"
    assert bench_search.main(["--data", str(root), "--queries", "5", "--naive-queries", "2", "--scales", "1,2",
                              "--json", str(tmp_path / "search.json"), "--md", str(md)]) == 0
    s = json.loads((tmp_path / "search.json").read_text())
    assert {(r["setting"], r["scale"]) for r in s["rows"]} == {("paper", 1), ("all", 1), ("all", 2)}
    assert all(s["best_match_agrees"].values())
    all2 = next(r for r in s["rows"] if r["setting"] == "all" and r["scale"] == 2 and r["impl"] == "packed")
    all1 = next(r for r in s["rows"] if r["setting"] == "all" and r["scale"] == 1 and r["impl"] == "packed")
    assert all2["candidates_mean"] == 2 * all1["candidates_mean"]
    assert bench_rollout.main(["--data", str(root), "--segmenters", "hsv", "--episodes", "2", "--max-steps", "5",
                               "--processes", "1", "--json", str(tmp_path / "rollout.json"), "--md", str(md)]) == 0
    r = json.loads((tmp_path / "rollout.json").read_text())["results"][0]
    assert r["steps"] == 10 and r["one_process"]["steps_per_s"] > 0
    assert set(r["one_process"]["ms_per_step"]) == set(bench_rollout.PARTS)
    text = md.read_text()
    assert text.startswith("# Performance") and "## Search" in text and "## Rollout throughput" in text
    # rerunning one benchmark replaces its section and keeps the other
    assert bench_search.main(["--data", str(root), "--queries", "3", "--naive-queries", "1", "--scales", "1",
                              "--json", str(tmp_path / "search.json"), "--md", str(md)]) == 0
    again = md.read_text()
    assert again.count("## Search") == 1 and "## Rollout throughput" in again


def test_benchmarks_reject_bad_arguments(capsys):
    from policy.tools import bench_rollout, bench_search

    with pytest.raises(SystemExit):
        bench_search.main(["--scales", "0"])
    assert "--scales must be integers >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench_rollout.main(["--segmenters", "nope"])
    assert "unknown segmenter" in capsys.readouterr().err


def test_rollout_report_states_each_goal_and_rewrites_from_its_json(tmp_path):
    from policy.tools import bench_rollout

    def res(name, steps_per_s, seg_ms):
        ms = dict.fromkeys(bench_rollout.PARTS, 2.0) | {"segmentation": seg_ms}
        return {"segmenter": name, "episodes": 1, "steps": 10, "one_process": {
            "steps_per_s": steps_per_s, "steps_per_cpu_s": steps_per_s, "ms_per_step": ms}}

    payload = {"command": "python -m policy.tools.bench_rollout", "machine": "x", "load_at_start": 1.0, "search": "ours",
               "scene": "D", "max_steps": 5, "tasks": None,
               "results": [res("hsv", 55.0, 1.0), res("fastsam", 9.6, 88.0), res("grounded", 26.0, 23.0)]}
    js, md = tmp_path / "rollout.json", tmp_path / "performance.md"
    js.write_text(json.dumps(payload))
    assert bench_rollout.main(["--report-only", "--json", str(js), "--md", str(md)]) == 0
    text = md.read_text()
    assert "hsv, one process: 55.0 steps/s (goal: at least 40 per core): met." in text
    assert "grounded, one process: 26.0 steps/s (goal: at least 20): met." in text
    # six other parts at 2 ms: 12 ms beside segmentation, so the goal's 50 ms leave it 38
    assert ("fastsam, one process: 9.6 steps/s (goal: at least 20): not met; segmentation takes 88.0 of its 100.0 ms "
            "per step, where the goal leaves it 38.0 ms beside the other parts' 12.0.") in text
    assert json.loads(js.read_text()) == payload  # the numbers are the run's, unchanged
    with pytest.raises(SystemExit):
        bench_rollout.main(["--report-only", "--json", str(tmp_path / "none.json"), "--md", str(md)])
