"""The benchmark CLI end to end on a tiny render set, and the render cache."""

from __future__ import annotations

import json

import numpy as np
import pytest

from segmenters.tools import bench
from segmenters.metrics import dice, iou, score_masks
from tests.cli_helpers import exit_code


def test_iou_and_dice():
    a = np.zeros((2, 4, 4), bool)
    b = np.zeros((2, 4, 4), bool)
    a[0, :2] = True  # 8 px
    b[0, 1:3] = True  # 8 px, 4 shared
    assert iou(a, b).tolist() == [4 / 12, 1.0]  # both empty counts as a match
    assert dice(a, b).tolist() == [0.5, 1.0]


def test_score_masks_counts_scored_and_absent_frames():
    gt = np.zeros((3, 10, 10), bool)
    gt[0, :4, :4] = True  # 16 px: scored
    gt[1, 0, :3] = True  # 3 px: neither scored nor absent
    pred = np.zeros_like(gt)
    pred[0, :4, :2] = True
    pred[2, 5, 5] = True  # a false positive where the object is absent
    s, per = score_masks(pred, gt)
    assert (s.scored, s.absent) == (1, 1)
    assert s.iou == pytest.approx(0.5) and s.false_positive_rate == 1.0
    assert per[0] == pytest.approx(0.5) and np.isnan(per[1]) and np.isnan(per[2])


@pytest.mark.slow
def test_bench_writes_rows_and_later_runs_add_rows(tmp_path):
    out = tmp_path / "segmentation.md"
    args = ["--scenes", "A,D", "--n", "3", "--first-steps", "1", "--out", str(out)]
    assert bench.main(["--segmenters", "hsv", *args]) == 0
    text = out.read_text()
    assert "python -m segmenters.tools.bench --segmenters hsv --scenes A,D" in text
    assert "| hsv |" in text and "oracle" not in text.split("## Per object")[0]
    assert (tmp_path / "segmentation" / "examples_hsv.png").stat().st_size > 1000
    # a later segmenter adds its rows by running the same command; the hsv rows stay
    assert bench.main(["--segmenters", "oracle:dilate=0", *args]) == 0
    text = out.read_text()
    summary = text.split("## Per object")[0]
    assert "| hsv |" in summary and "| oracle (privileged) | 1.000 | 1.000 | 1.000 | 1.000 |" in summary
    record = json.loads((tmp_path / "segmentation" / "oracle.json").read_text())
    assert record["privileged"] is True and record["scores"]["D"]["static"]["drawer_handle"]["iou"] == 1.0
    assert set(record["block_choice"]["A-C"]) == {"place_in_slider", "place_in_drawer", "stack_block",
                                                  "unstack_block", "push_into_drawer"}
    assert not (tmp_path / "segmentation" / "examples_oracle.png").exists()  # privileged: no failure figure


def test_bench_rejects_unknown_segmenters(capsys):
    assert exit_code(bench.main, ["--segmenters", "hsv,fsam", "--out", "/nonexistent/x.md"]) == 2
    assert "unknown segmenter 'fsam'; choose one of: fastsam, grounded, hsv, oracle" in capsys.readouterr().err


def test_render_cache_round_trip(tmp_path, monkeypatch):
    from segmenters.tools.renders import load_renders

    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path))
    a = load_renders(["B"], 2, seed=5)
    files = list((tmp_path / "segmentation").glob("renders-*.npz"))
    assert len(files) == 1
    b = load_renders(["B"], 2, seed=5)
    for key in ("rgb_static", "seg_static", "rgb_gripper", "seg_gripper", "robot_obs", "scene_obs"):
        assert np.array_equal(getattr(a, key), getattr(b, key))
    assert list(a.aim) == ["red_block", "blue_block"] and list(a.scene) == ["B", "B"]
    # the gripper camera sees what it was aimed at
    from sim.parts import PART_IDS as SIM_PART_IDS

    assert (a.seg_gripper[0] == SIM_PART_IDS["red_block"]).sum() > 20


def test_demo_states_re_render_the_data_sets_frames_and_bench_on_them(tiny, tmp_path, monkeypatch, capsys):
    from segmenters.tools.renders import demo_frames, load_demo_states
    from sim.dataset import CalvinSplit

    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    data, _ = tiny
    picks = demo_frames(data, "D", 4, seed=0)
    assert len(picks) == 4 and all(sp == "validation" for _, sp, _ in picks)
    assert picks == demo_frames(data, "D", 4, seed=0) and [p[0] for p in picks] == sorted(p[0] for p in picks)
    states = load_demo_states(data, ["D"], 4, seed=0)
    split = CalvinSplit(data / "validation")
    for k, (i, _, task) in enumerate(picks):
        assert states.aim[k] == task and states.scene[k] == "D"
        stored = split.frame(i)
        np.testing.assert_allclose(states.robot_obs[k], stored["robot_obs"], atol=1e-6)
        for view in ("static", "gripper"):  # the re-render shows what the camera saw when it was recorded
            diff = np.abs(states.rgb(view)[k].astype(int) - stored[f"rgb_{view}"].astype(int)).max(-1)
            assert (diff <= 8).mean() > 0.98, (i, view, (diff <= 8).mean())
    assert len(list((tmp_path / "cache" / "segmentation").glob("demo-states-*.npz"))) == 1
    with pytest.raises(ValueError, match=r"holds no annotated windows of scene 'B'"):
        demo_frames(data, "B", 4, seed=0)
    out = tmp_path / "demos.md"
    args = ["--states", "demos", "--data", str(data), "--scenes", "A,D", "--n", "3", "--out", str(out), "--no-figure"]
    assert bench.main(["--segmenters", "oracle", *args]) == 0
    text = out.read_text()
    assert ("drawn from the annotated windows of the demonstrations" in text
            and "| oracle (privileged) | 1.000 |" in text)
    record = json.loads((tmp_path / "demos" / "oracle.json").read_text())
    assert record["render_set"]["states"] == "demos" and "block_choice" not in record  # no first steps by default
    assert exit_code(bench.main, ["--segmenters", "oracle", "--states", "demos", "--data", str(tmp_path / "none"),
                                  "--out", str(out)]) == 2
    assert "holds no annotated windows of scene 'A'" in capsys.readouterr().err


def test_fastsam_training_renders_mix_in_demonstration_frames_from_alternate_windows(tiny, tmp_path, monkeypatch):
    from segmenters.tools.fastsam_train import parse_args, split_renders
    from segmenters.tools.renders import demo_frames

    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    data, _ = tiny
    even, odd = demo_frames(data, "A", 10_000, 0, part=0), demo_frames(data, "A", 10_000, 0, part=1)
    assert even and odd and not {i for i, _, _ in even} & {i for i, _, _ in odd}
    assert len(even) + len(odd) == len(demo_frames(data, "A", 10_000, 0))
    r = split_renders(["A"], 8, seed=3, demo_share=0.5, data=data, part=1)
    assert len(r) == 4 and list(r.aim[:2]) != list(r.aim[2:])  # 2 aimed states, then 2 demonstration frames
    assert set(r.aim[2:]) <= {t for _, _, t in odd}
    assert len(split_renders(["A"], 8, seed=3)) == 4
    with pytest.raises(SystemExit):
        parse_args(["--out", str(tmp_path), "--demo-share", "1.5"])


def test_bench_under_a_shift_renders_the_same_states_shifted(tmp_path):
    from segmenters.tools import bench
    from segmenters.tools.renders import load_renders
    from tests.cli_helpers import exit_code

    clean = load_renders(["D"], 2, 0, cache=False)
    noisy = load_renders(["D"], 2, 0, cache=False, shift="noise:1")
    assert np.array_equal(clean.scene_obs, noisy.scene_obs) and np.array_equal(clean.seg_static, noisy.seg_static)
    assert not np.array_equal(clean.rgb_static, noisy.rgb_static)
    out = tmp_path / "noise.md"
    assert bench.main(["--segmenters", "hsv", "--scenes", "D", "--n", "2", "--shift", "noise:1", "--no-figure",
                       "--out", str(out)]) == 0
    assert "**Visual shift noise:1**" in out.read_text()
    assert exit_code(bench.main, ["--states", "demos", "--shift", "noise", "--out", str(tmp_path / "x.md")]) == 2
    assert exit_code(bench.main, ["--shift", "fog", "--out", str(tmp_path / "y.md")]) == 2


def test_bench_shifts_reports_robustness_and_reruns_only_what_is_missing(tmp_path, monkeypatch):
    from segmenters.tools import bench_shifts

    out = tmp_path / "shifts.md"
    args = ["--segmenters", "hsv,oracle", "--shifts", "gain", "--layouts", "sim/layouts/L1.json", "--n", "2",
            "--out", str(out)]
    assert bench_shifts.main(args) == 0
    text = out.read_text()
    assert "| gain:2 |" in text and "(x1.00)" in text  # the oracle reads ground truth: unmoved
    assert "| layout L1 |" in text and "each layout of `sim/layouts/L1.json`, clean" in text
    assert (tmp_path / "shifts" / "masks_heatmap.png").stat().st_size > 1000
    kept = json.loads((tmp_path / "shifts" / "masks.json").read_text())["masks"]
    assert {tuple(m["key"]) for m in kept} == {(s, sh) for s in ("hsv", "oracle (privileged)")
                                               for sh in ("clean", "gain:1", "gain:2", "layout L1")}
    calls = []
    monkeypatch.setattr(bench_shifts, "measure", lambda *a, **k: calls.append(a))
    assert bench_shifts.main(args) == 0 and calls == []  # everything kept
    assert exit_code(bench_shifts.main, ["--shifts", "fog", "--out", str(out)]) == 2
    assert exit_code(bench_shifts.main, ["--layouts", "nope.json", "--out", str(out)]) == 2
