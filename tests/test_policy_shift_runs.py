"""policy.tools.shift_runs: runs under shifts paired with clean ones, the report, the worst shifts for masks."""

from __future__ import annotations

import json

import pytest

from tests.cli_helpers import exit_code


def test_worst_shifts_skip_privileged_segmenters_and_severity_one(tmp_path):
    from policy.tools.shift_runs import worst_shifts

    rows = [{"segmenter": s, "shift": sh, "iou": {"static": st, "gripper": gr}} for s, sh, st, gr in [
        ("hsv", "clean", 1.0, 1.0), ("hsv", "noise:2", 0.2, 0.2), ("hsv", "blur:2", 0.5, 0.5),
        ("hsv", "gain:2", 0.9, 0.9),
        ("hsv", "gain:1", 0.0, 0.0), ("oracle", "clean", 1.0, 1.0), ("oracle", "gain:2", 0.0, 0.0)]]
    rows += [{"segmenter": "grounded", "shift": sh, "iou": {"static": v, "gripper": v}}
             for sh, v in (("clean", 1.0), ("noise:2", 0.9), ("blur:2", 0.9), ("gain:2", 0.1))]
    rows = [{**r, "key": [r["segmenter"], r["shift"]]} for r in rows]
    # a layout's row is measured clean in another scene: neither D's clean nor a shift
    rows.append({"segmenter": "hsv", "shift": "clean", "key": ["hsv", "layout L1"],
                 "iou": {"static": 0.1, "gripper": 0.1}})
    path = tmp_path / "masks.json"
    path.write_text(json.dumps({"masks": rows}))
    assert worst_shifts(path, 2) == ["gain", "noise"]  # mean robustness: gain 0.5, noise 0.55, blur 0.7
    with pytest.raises(ValueError, match="run python -m segmenters.tools.bench_shifts first"):
        worst_shifts(tmp_path / "none.json", 2)


@pytest.mark.slow
def test_runs_pair_each_shift_with_clean_and_write_the_report(tiny, tmp_path, monkeypatch):
    from policy.tools import shift_runs

    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "shifts.md"
    # the tiny data set lacks some neutral tasks' demonstrations: the tasks protocol on one task of it
    argv = ["--segmenters", "hsv", "--search", "ours", "--protocols", "tasks", "--tasks-per", "2", "--shifts", "noise",
            "--layouts", "none",
            "--tasks-shifts", "noise", "--tasks", "open_drawer", "--max-steps", "4", "--workers", "1",
            "--data", str(root), "--runs", str(tmp_path / "runs"), "--out", str(out)]
    assert shift_runs.main(argv) == 0
    for name in ("hsv-tasks-clean", "hsv-tasks-noise"):
        assert (tmp_path / "runs" / name / "episodes.jsonl").is_file(), name
    assert not (tmp_path / "runs" / "hsv-neutral-clean").exists()
    cfg = json.loads((tmp_path / "runs" / "hsv-tasks-noise" / "config.json").read_text())
    assert cfg["shift"]["name"] == "noise:2" and cfg["seed"] == 1
    rows = json.loads((tmp_path / "shifts" / "policy.json").read_text())["rows"]
    noise = next(r for r in rows if r["protocol"] == "tasks" and r["shift"] == "noise")
    assert noise["paired"]["n"] == 2 and "p_holm" in noise["paired"]
    text = out.read_text()
    assert "## The policy under visual shifts" in text and "| noise |" in text
    assert f"data build {cfg['data_identity']['training']['manifest'][:8]};" in text  # the build the runs read
    assert (tmp_path / "shifts" / "policy_heatmap.png").is_file() and "](shifts/policy_heatmap.png)" in text
    assert shift_runs.main([*argv, "--report-only"]) == 0


def test_heatmap_draws_both_protocols_with_significance_and_partial_runs(tmp_path):
    """Neutral above tasks; a protocol with shift rows adds a band of its own."""
    import imageio.v3 as iio

    from policy.tools.shift_runs import heatmap

    def row(protocol, shift, rate, episodes=100, p=0.5):
        return {"segmenter": "hsv", "protocol": protocol, "shift": shift, "rate": rate, "episodes": episodes,
                "robustness": None if shift == "clean" else rate / 0.9, "paired": {"p_holm": p}}

    neutral = [row("neutral", "clean", 0.9), row("neutral", "noise", 0.6, p=0.01)]
    heatmap(neutral, ["hsv"], tmp_path / "one.png", {"neutral": 100})
    both = neutral + [row("tasks", "clean", 0.9, 102), row("tasks", "jpeg", 0.5, 40)]
    heatmap(both, ["hsv"], tmp_path / "two.png", {"neutral": 100, "tasks": 102})
    one, two = iio.imread(tmp_path / "one.png"), iio.imread(tmp_path / "two.png")
    assert two.shape[0] > one.shape[0] and two.shape[1] == one.shape[1]
    heatmap([row("neutral", "clean", 0.9)], ["hsv"], tmp_path / "none.png")  # no shift run yet: no picture
    assert not (tmp_path / "none.png").exists()


def test_bad_shift_names_are_clear_errors(capsys):
    from policy.tools import shift_runs

    assert exit_code(shift_runs.main, ["--shifts", "fog", "--tasks-shifts", "noise"]) == 2
    assert "unknown shift 'fog'" in capsys.readouterr().err
    assert exit_code(shift_runs.main, ["--versus", "nope", "--tasks-shifts", "noise", "--report-only"]) == 2
    assert "--versus 'nope': unknown segmenter 'nope'; choose one of" in capsys.readouterr().err


def test_layouts_are_paired_with_d_clean_by_episode(tmp_path):
    from types import SimpleNamespace

    from policy.tools.shift_runs import collect_layouts, folder, layout_folder, layouts_markdown

    def write(path, wins):
        path.mkdir(parents=True)
        (path / "episodes.jsonl").write_text("".join(json.dumps({"id": i, "success": w}) + "\n"
                                                     for i, w in enumerate(wins)))

    write(folder(tmp_path, "hsv", "neutral", "clean"), [True] * 8 + [False] * 2)
    write(layout_folder(tmp_path, "hsv", "sim/layouts/L1.json"), [False] * 8 + [False, True])
    rows = collect_layouts(tmp_path, ["hsv"], ["sim/layouts/L1.json", "sim/layouts/L2.json"])
    l1 = rows[0]
    assert l1["layout"] == "L1" and l1["rate"] == 0.1 and l1["paired"]["only_a"] == 8 and l1["paired"]["only_b"] == 1
    assert l1["robustness"] == pytest.approx(0.1 / 0.8) and rows[1]["episodes"] == 0
    lo, hi = l1["robustness_ci95"]
    assert 0 <= lo < l1["robustness"] < hi  # its paired bootstrap interval holds it
    text = layouts_markdown(rows, ["hsv"], SimpleNamespace(layouts="sim/layouts/*.json", neutral=10))
    assert f"| L1 | 10 (x0.12* [{lo:.2f}, {hi:.2f}])" in text and "| L2 | - |" in text


def test_segmenters_are_paired_with_the_reference_per_shift(tmp_path):
    from policy.tools.shift_runs import folder, versus, versus_markdown

    def write(seg, shift, wins):
        path = folder(tmp_path, seg, "neutral", shift)
        path.mkdir(parents=True)
        (path / "episodes.jsonl").write_text("".join(json.dumps({"id": i, "success": w}) + "\n"
                                                     for i, w in enumerate(wins)))

    write("hsv", "clean", [True] * 20)
    write("hsv", "noise", [False] * 20)  # hsv breaks under noise ...
    write("grounded", "clean", [True] * 19 + [False])
    write("grounded", "noise", [True] * 18 + [False] * 2)  # ... grounded holds up
    rows = versus(tmp_path, ["hsv", "grounded", "oracle"], {"neutral": ["noise", "jpeg"]}, "hsv")
    noise = next(r for r in rows if r["shift"] == "noise")
    assert noise["diff"] == pytest.approx(0.9) and noise["paired"]["only_b"] == 18 and noise["paired"]["only_a"] == 0
    assert noise["paired"]["p_holm"] < 0.05
    clean = next(r for r in rows if r["shift"] == "clean")
    assert clean["paired"]["only_a"] == 1 and clean["paired"]["p_holm"] == 1.0
    assert {r["shift"] for r in rows} == {"clean", "noise"}  # jpeg has not run; oracle has no runs
    text = versus_markdown(rows, ["hsv", "grounded", "oracle"], "hsv")
    assert noise["ci95"][0] <= noise["diff"] <= noise["ci95"][1]  # a paired bootstrap interval (BCa, seeded)
    assert "| noise | +90* [+70, +100] (18 / 0) | - |" in text and "| clean | -5 [-25, +0] (0 / 1) | - |" in text
    assert versus(tmp_path, ["grounded"], {"neutral": ["noise"]}, "hsv") == []
    assert "| noise | +90* [+70, +100] (18 / 0), 20 of 100 so far |" in versus_markdown(rows, ["hsv", "grounded"],
                                                                                        "hsv", {"neutral": 100})


def test_variants_are_paired_with_their_defaults(tmp_path):
    from policy.tools.shift_runs import default_of, folder, variants, variants_markdown, versus

    def write(seg, shift, wins):
        path = folder(tmp_path, seg, "neutral", shift)
        path.mkdir(parents=True)
        (path / "episodes.jsonl").write_text("".join(json.dumps({"id": i, "success": w}) + "\n"
                                                     for i, w in enumerate(wins)))

    sim_rand = "grounded:weights=sim_rand"
    assert default_of(sim_rand) == "grounded" and default_of("hsv") == "hsv"
    assert variants(["hsv", "grounded", sim_rand, "fastsam:weights=sim_rand"]) == [(sim_rand, "grounded")]
    write("grounded", "clean", [True] * 20)
    write("grounded", "noise", [False] * 16 + [True] * 4)  # the old weights break under noise ...
    write(sim_rand, "clean", [True] * 20)
    write(sim_rand, "noise", [True] * 19 + [False])  # ... the retrained ones hold up
    pairs = variants(["hsv", "grounded", sim_rand])
    rows = [r for v, d in pairs for r in versus(tmp_path, [d, v], {"neutral": ["noise"]}, d)]
    noise = next(r for r in rows if r["shift"] == "noise")
    assert noise["reference"] == "grounded" and noise["diff"] == pytest.approx(0.75)
    assert noise["paired"]["only_b"] == 16 and noise["paired"]["only_a"] == 1 and noise["paired"]["p_holm"] < 0.05
    text = variants_markdown(rows, pairs, {"neutral": 20})
    assert "| shift | grounded [weights=sim_rand] − grounded |" in text
    assert "| noise | +75* [" in text and "(16 / 1) |" in text and "| clean | +0 [+0, +0] (0 / 0) |" in text


def test_layout_segmenters_are_paired_with_the_reference_per_layout(tmp_path):
    from policy.tools.shift_runs import layout_folder, versus, versus_markdown

    def write(seg, lay, wins):
        path = layout_folder(tmp_path, seg, lay)
        path.mkdir(parents=True)
        (path / "episodes.jsonl").write_text("".join(json.dumps({"id": i, "success": w}) + "\n"
                                                     for i, w in enumerate(wins)))

    lays = ["sim/layouts/L1.json", "sim/layouts/L2.json", "sim/layouts/L3.json"]
    write("hsv", lays[0], [False] * 12 + [True] * 8)
    write("oracle", lays[0], [True] * 20)  # hsv's masks lose 12 episodes the oracle's solve
    write("hsv", lays[1], [True] * 20)
    write("oracle", lays[1], [True] * 19 + [False])
    write("hsv", lays[2], [True] * 5)  # oracle's L3 has not run
    rows = versus(tmp_path, ["hsv", "oracle"], {}, "hsv", lays)
    assert [r["shift"] for r in rows] == ["layout L1", "layout L2"]
    l1 = rows[0]
    assert l1["diff"] == pytest.approx(0.6) and l1["paired"]["only_b"] == 12 and l1["paired"]["p_holm"] < 0.05
    assert rows[1]["paired"]["only_a"] == 1 and rows[1]["paired"]["p_holm"] == 1.0
    assert "| layout L1 | +60* [+40, +80] (12 / 0) |" in versus_markdown(rows, ["hsv", "oracle"], "hsv")
    assert versus(tmp_path, ["oracle"], {}, "hsv", lays) == []


def test_columns_are_titled_like_table_rows():
    from policy.tools.shift_runs import header

    assert header("hsv") == "hsv" and header("grounded:weights=sim_rand") == "grounded [weights=sim_rand]"


def test_runs_made_on_other_data_are_refused_before_anything_is_paired(tiny, tmp_path, capsys):
    """Episodes are paired by id across runs: a run folder made on another build of the data set (its
    data_identity differs) would pair other demonstrations' episodes, so shift_runs refuses it."""
    from policy.run_config import data_identity
    from policy.tools import shift_runs

    root, _ = tiny
    runs = tmp_path / "runs"

    def write(seg, shift, manifest):
        path = shift_runs.folder(runs, seg, "neutral", shift)
        path.mkdir(parents=True)
        (path / "episodes.jsonl").write_text(json.dumps({"id": 0, "success": True}) + "\n")
        (path / "config.json").write_text(json.dumps({"data_identity": {"training": {"manifest": manifest}}}))

    here = data_identity(root)["training"]["manifest"]
    write("hsv", "clean", here)
    write("grounded", "clean", "0123456789abcdef")  # another build
    argv = ["--segmenters", "hsv,grounded", "--protocols", "neutral", "--shifts", "noise", "--tasks-shifts", "noise",
            "--layouts", "none", "--data", str(root), "--runs", str(runs), "--out", str(tmp_path / "s.md")]
    assert shift_runs.main(argv) == 2
    err = capsys.readouterr().err
    assert "grounded-neutral-clean (01234567)" in err and "made on other data" in err
    assert not shift_runs.folder(runs, "hsv", "neutral", "noise").exists()  # nothing ran
    assert shift_runs.main([*argv, "--report-only"]) == 2 and not (tmp_path / "s.md").exists()
    assert shift_runs.other_data([shift_runs.folder(runs, "hsv", "neutral", "clean")]) == []
