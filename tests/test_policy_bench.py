"""The two policy benchmarks run end to end on the tiny data set and write their report sections."""

from __future__ import annotations

import json
import sys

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

    payload = {"command": "python -m policy.tools.bench_rollout", "machine": "x", "load_at_start": 1.0,
               "search": "ours", "scene": "D", "max_steps": 5, "tasks": None,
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


@pytest.mark.slow
def test_index_benchmark_builds_from_scratch_and_reports_the_goal(tiny, tmp_path, monkeypatch):
    from policy.tools import bench_index

    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    js, md = tmp_path / "index.json", tmp_path / "performance.md"
    args = ["--data", str(root), "--workers", "1", "--json", str(js), "--md", str(md)]
    assert bench_index.main(["--segmenters", "hsv", *args]) == 0
    first = json.loads(js.read_text())["rows"]
    # a rerun of the same setting keeps the measured row and measures only the new segmenter
    assert bench_index.main(["--segmenters", "hsv,oracle", *args]) == 0
    rows = json.loads(js.read_text())["rows"]
    assert rows[0] == first[0]
    assert [r["segmenter"] for r in rows] == ["hsv", "oracle"]
    for r in rows:  # a fresh folder each: every window segmented, none reused
        assert r["windows"] > 0 and r["frames"] > r["windows"] and r["seconds"] > 0 and r["bytes_on_disk"] > 0
        assert r["goal_met"] is True and r["exports_made"] == []
    assert not (tmp_path / "cache" / "index").exists()  # the project's index cache is not touched
    text = md.read_text()
    assert "## Mask index build" in text and "| met |" in text
    # the report is rewritten from the JSON alone
    md.unlink()
    assert bench_index.main(["--report-only", "--json", str(js), "--md", str(md)]) == 0
    assert "## Mask index build" in md.read_text()
    with pytest.raises(SystemExit):
        bench_index.main(["--segmenters", "nope"])


@pytest.mark.slow
def test_a_killed_index_benchmark_removes_its_temporary_index(tiny, tmp_path):
    import os
    import signal
    import subprocess
    import time

    root, _ = tiny
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp), "SEARCH_POLICY_CACHE": str(tmp_path / "cache")}
    cmd = [sys.executable, "-m", "policy.tools.bench_index", "--data", str(root), "--segmenters", "oracle",
           "--workers", "1", "--json", str(tmp_path / "i.json"), "--md", str(tmp_path / "p.md")]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not list(tmp.glob("bench-index-*")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert list(tmp.glob("bench-index-*")), "the benchmark never made its temporary index folder"
    proc.send_signal(signal.SIGTERM)  # mid-build: the folder exists only while a build runs
    assert proc.wait(timeout=60) == 143
    assert not list(tmp.glob("bench-index-*"))


def test_index_report_says_how_far_a_build_is_from_the_goal(tmp_path):
    from policy.tools import bench_index

    row = {"segmenter": "fastsam", "label": "fastsam", "windows": 421, "frames": 40000, "seconds": 3600.0, "workers": 2,
           "bytes_on_disk": 2**20, "exports_made": ["fastsam-x"], "frames_per_s": 40000 / 3600.0, "goal_met": False}
    text = bench_index.markdown({"command": "c", "machine": "m", "load_at_start": 0.5, "data": "d",
                                 "goal_seconds": 1200.0, "rows": [row]}, tmp_path / "index_build.json")
    assert "| fastsam * | 421 | 40000 | 2 | 60.0 min (3600 s) | 11.1 | 1.0 MiB | not met |" in text
    assert ("fastsam: 60.0 min, 3.0x the goal of 20 min: not met. "
            "At 11.1 frames/s on 2 workers, meeting it takes 33.3") in text


def test_every_benchmark_names_the_cpu_it_ran_on():
    from sim.machine import cpu, cpu_model, describe

    line = describe()
    assert cpu_model() and f"({cpu()})" in line and cpu().startswith(cpu_model())
    assert f"{__import__('os').cpu_count()} cores" in line


def test_the_machine_line_tells_two_cpus_of_one_model_name_apart():
    from sim.machine import vector_isa

    # the two "AMD EPYC" hosts of this project: a Zen 5 with AVX-512 and an earlier one with AVX2 only
    assert vector_isa("fpu sse2 avx avx2 avx512f avx512bw") == "AVX-512"
    assert vector_isa("fpu sse2 avx avx2 fma") == "AVX2"
    assert vector_isa("fpu sse sse2") == "SSE"
    assert vector_isa("") is None
