"""policy.tools.scaling: the nested data sets' commands, the runs per size, costs and the report."""

from __future__ import annotations

import json

import pytest

from tests.cli_helpers import exit_code


def test_size_k_is_collect_with_2k_recordings_per_task(tmp_path, monkeypatch):
    from policy.tools import scaling

    calls = []
    monkeypatch.setattr(scaling.subprocess, "run", lambda cmd, check: calls.append(cmd))
    scaling.build(4, str(tmp_path / "data"), 2)
    (cmd,) = calls
    assert cmd[1:4] == ["-m", "sim.demos.collect", "--out"] and cmd[4] == str(tmp_path / "data_x4")
    assert cmd[cmd.index("--per-task") + 1] == "8" and "--seed" not in cmd  # seed 0: nested recordings
    assert scaling.data_folder(1, "d") == scaling.Path("d")
    assert "--reuse" not in cmd  # no smaller size is complete
    # a complete smaller size lends its recordings: the largest of them
    monkeypatch.setattr(scaling, "data_folder", lambda k, base: scaling.Path(f"{base}_x{k}"))
    from sim.demos import collect

    monkeypatch.setattr(collect, "is_complete", lambda out: str(out).endswith(("_x1", "_x2")))
    calls.clear()
    scaling.build(4, "d", 2, smaller=(1, 2, 4))
    assert calls[0][calls[0].index("--reuse") + 1] == "d_x2" and "--instructions" not in calls[0]
    calls.clear()
    scaling.build(4, "d", 2, smaller=(1, 2, 4), instructions="old_train.json")  # the set 1x was made with
    assert calls[0][calls[0].index("--instructions") + 1] == "old_train.json"


@pytest.mark.slow
def test_runs_per_size_write_success_and_costs(tiny, tmp_path, monkeypatch):
    from policy.tools import scaling

    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "scaling.md"
    argv = ["--sizes", "1", "--base", str(root), "--segmenters", "hsv", "--presets", "ours", "--protocols", "tasks",
            "--tasks", "open_drawer", "--tasks-per", "1", "--max-steps", "4", "--workers", "1",
            "--runs", str(tmp_path / "runs"), "--out", str(out), "--run"]
    assert scaling.main(argv) == 0
    res = json.loads(out.with_suffix(".json").read_text())
    size = res["sizes"]["1"]
    assert size["runs"]["hsv-ours"]["tasks"]["episodes"] == 1
    c = size["costs"]["hsv"]
    assert c["searches"] >= 1 and c["search_ms_p50"] > 0 and c["index_disk_mb"] > 0 and c["build"]["seconds"] >= 0
    assert "| hsv-ours | tasks |" in out.read_text() and out.with_suffix(".png").is_file()
    from policy.run_config import data_identity

    build = data_identity(root, ("training",))["training"]["manifest"][:8]
    assert size["build"] == build and f"windows, build {build})" in out.read_text()  # which data each size read
    # a report of what has run builds no index: oracle has not run, so its costs wait
    import policy.index

    built = policy.index.build_index

    def only_built(data, seg, **kw):
        if seg == "oracle":
            pytest.fail("report-only built the index of a segmenter that has not run")
        return built(data, seg, **kw)

    monkeypatch.setattr(policy.index, "build_index", only_built)
    assert scaling.main([*argv[:5], "hsv,oracle", *argv[6:-1], "--report-only"]) == 0
    costs = json.loads(out.with_suffix(".json").read_text())["sizes"]["1"]["costs"]
    assert costs["oracle"] == {"pending": "no oracle run of this size yet"}


def test_bad_sizes_and_no_action_are_clear_errors(capsys):
    from policy.tools import scaling

    assert exit_code(scaling.main, ["--sizes", "0", "--report-only"]) == 2
    assert "multiples >= 1" in capsys.readouterr().err
    assert exit_code(scaling.main, ["--sizes", "1,2"]) == 2
    assert "give --build, --run, --train-lcbc or --report-only" in capsys.readouterr().err


def test_the_learned_baseline_reuses_the_shipped_weights_only_on_their_own_build(tiny, tmp_path, monkeypatch):
    from policy.lcbc import policy as lcbc_policy
    from policy.run_config import data_identity
    from policy.tools import scaling

    root, _ = tiny
    shipped = tmp_path / "shipped" / "lcbc.pt"
    shipped.parent.mkdir()
    shipped.write_bytes(b"weights")
    report = {"scenes": ["A", "B", "C"], "data": data_identity(root, ("training",))["training"]}
    shipped.with_suffix(".json").write_text(json.dumps(report))
    monkeypatch.setattr(lcbc_policy, "DEFAULT_WEIGHTS", shipped)
    calls = []
    monkeypatch.setattr(scaling.subprocess, "run", lambda cmd, check: calls.append(cmd))
    monkeypatch.setattr(lcbc_policy, "load_weights", lambda p: {"config": {"mixtures": 5, "channels": [8, 16]}})
    args = scaling.argparse.Namespace(runs=str(tmp_path / "runs"), base=str(root))
    scaling.train_lcbc(1, args)  # size 1 is the shipped weights' own build: copied, not trained
    assert calls == [] and scaling.lcbc_weights(scaling.Path(args.runs), 1).read_bytes() == b"weights"
    report["data"] = {"manifest": "0" * 40}  # another build: trained with the shipped recipe
    shipped.with_suffix(".json").write_text(json.dumps(report))
    args.runs = str(tmp_path / "runs2")
    scaling.train_lcbc(1, args)
    (cmd,) = calls
    assert cmd[cmd.index("--config") + 1] == "mixtures=5,channels=8-16" and cmd[cmd.index("--data") + 1] == str(root)


def test_the_gap_between_presets_is_paired_per_size_and_worded_only_when_complete():
    from policy.tools.scaling import gap_words, preset_gaps

    n = 60
    ids = range(n)
    # ours wins 45 of 60 at every size; paper 15 at 1x, 30 at 2x, 44 at 4x (nested: its wins only grow)
    ours = {i: i < 45 for i in ids}
    paper = {k: {i: i < w for i in ids} for k, w in ((1, 15), (2, 30), (4, 44))}
    out = {}
    for k in (1, 2, 4):
        out[(k, "hsv-ours", "tasks")] = ours
        out[(k, "hsv-paper", "tasks")] = paper[k]
    (g,) = preset_gaps(out, [1, 2, 4], ["hsv"], ["ours", "paper"], {"tasks": n})
    assert [r["size"] for r in g["sizes"]] == [1, 2, 4] and all(r["paired"] == n for r in g["sizes"])
    assert g["sizes"][0]["gap"] == pytest.approx(30 / n) and g["sizes"][0]["ci95"][0] > 0
    assert g["sizes"][0]["p_holm"] >= g["sizes"][0]["p"]
    assert g["verdict"] == "closes" and g["sizes"][-1]["ci95"][0] <= 0
    assert g["own_change"] == {"from": 1, "to": 4, "paired": n, "diff": 29 / n, "p": g["own_change"]["p"]}
    words = gap_words(g)
    assert "closes the gap" in words and "+50.0 points at 1x" in words and "25.0 % at 1x to 73.3 % at 4x" in words
    # a gap that shrinks but stays measurable narrows; one that does not shrink does not close
    out[(4, "hsv-paper", "tasks")] = paper[2]
    assert preset_gaps(out, [1, 2, 4], ["hsv"], ["ours", "paper"], {"tasks": n})[0]["verdict"] == "narrows"
    for k in (2, 4):
        out[(k, "hsv-paper", "tasks")] = paper[1]
    assert preset_gaps(out, [1, 2, 4], ["hsv"], ["ours", "paper"], {"tasks": n})[0]["verdict"] == "does not close"
    out[(1, "hsv-paper", "tasks")] = ours  # no gap at 1x
    assert preset_gaps(out, [1, 2, 4], ["hsv"], ["ours", "paper"], {"tasks": n})[0]["verdict"] == "no gap"
    # a run short of its planned episodes (or a size missing) gives the figures so far and no verdict
    out[(4, "hsv-paper", "tasks")] = {i: False for i in range(10)}
    (g,) = preset_gaps(out, [1, 2, 4], ["hsv"], ["ours", "paper"], {"tasks": n})
    assert "verdict" not in g and g["sizes"][-1]["paired"] == 10
    assert "runs incomplete, no verdict yet; gap so far" in gap_words(g)
    (g,) = preset_gaps({}, [1, 2], ["hsv"], ["ours", "paper"], {"tasks": n})
    assert g["sizes"] == [] and gap_words(g).endswith("no verdict yet.")


def test_the_papers_own_figures_stand_beside_its_preset_at_the_largest_size():
    from policy.tools.scaling import published_lines

    run = {"episodes": 102, "rate": 0.5, "ci95": [0.4, 0.6]}
    res = {"sizes": {"1": {"windows": 421, "runs": {"hsv-paper": {"tasks": run}}},
                     "2": {"windows": 842, "runs": {"hsv-paper": {"tasks": {**run, "rate": 0.55}, "neutral": run},
                                                    "hsv-ours": {"tasks": run}}},
                     "4": {"windows": 1684, "runs": {"hsv-paper": {"tasks": {"episodes": 0}}}}}}
    (blank, line) = published_lines(res)
    assert "61.4 % (tasks) and 57.2 % (neutral)" in line and "at 2x (842 windows)" in line
    assert "hsv tasks 55.0 % [40, 60]; hsv neutral 50.0 % [40, 60]." in line and "not comparable" in line
    assert published_lines({"sizes": {"1": {"windows": 1, "runs": {"hsv-ours": {"tasks": run}}}}}) == []



def test_an_index_build_time_counts_its_resumed_parts_or_says_it_does_not():
    from policy.tools.scaling import build_cell

    assert build_cell({"seconds": 50.0, "workers": 1, "windows_built": 10, "chunk_seconds": 120.4}, 40) == "120"
    # older chunks untimed: the finishing call's time and its share of the windows
    assert build_cell({"seconds": 50.0, "workers": 1, "windows_built": 10, "chunk_seconds": None}, 40) == \
        "50 for 10 of 40 windows (resumed)"
    assert build_cell({"seconds": 50.0, "workers": 2, "windows_built": 40}, 40) == "50 (2 workers)"
    assert build_cell({}, 40) == "-"
