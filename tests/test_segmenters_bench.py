"""The benchmark CLI end to end on a tiny render set, and the render cache."""

from __future__ import annotations

import json

import numpy as np
import pytest

from segmenters import bench
from segmenters.metrics import dice, iou, score_masks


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
    assert "python -m segmenters.bench --segmenters hsv --scenes A,D" in text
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
    assert bench.main(["--segmenters", "hsv,fsam", "--out", "/nonexistent/x.md"]) == 2
    assert "unknown segmenter 'fsam'; choose one of: fastsam, grounded, hsv, oracle" in capsys.readouterr().err


def test_render_cache_round_trip(tmp_path, monkeypatch):
    from segmenters.renders import load_renders

    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path))
    a = load_renders(["B"], 2, seed=5)
    files = list((tmp_path / "segmentation").glob("renders-*.npz"))
    assert len(files) == 1
    b = load_renders(["B"], 2, seed=5)
    for key in ("rgb_static", "seg_static", "rgb_gripper", "seg_gripper", "robot_obs", "scene_obs"):
        assert np.array_equal(getattr(a, key), getattr(b, key))
    assert list(a.aim) == ["red_block", "blue_block"] and list(a.scene) == ["B", "B"]
    # the gripper camera sees what it was aimed at
    from segmenters.objects import SIM_PART_IDS

    assert (a.seg_gripper[0] == SIM_PART_IDS["red_block"]).sum() > 20
