"""Data sets recorded in calvin_env (python -m sim.demos.collect --env calvin) and the search over them.

They need calvin_env (not on PyPI: pip install -e ../shared/third_party/calvin_env and its
requirements); without it they are skipped, saying why."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.calvin import calvin_missing

pytestmark = pytest.mark.skipif(calvin_missing() is not None, reason=f"calvin_env unavailable: {calvin_missing()}")


@pytest.fixture
def calvin_data(calvin_tiny):
    return calvin_tiny


def test_the_collector_records_calvins_layout_cameras_and_scene_names(calvin_data):
    from sim.dataset import CalvinSplit, dataset_env

    man = json.loads((calvin_data / "training" / "manifest.json").read_text())
    assert man["settings"]["env"] == "calvin" and dataset_env(calvin_data / "training") == "calvin"
    info = np.load(calvin_data / "training" / "scene_info.npy", allow_pickle=True).item()
    assert list(info) == ["calvin_scene_A"]  # CALVIN's own names in scene_info.npy
    split = CalvinSplit(calvin_data / "training")
    assert [(w.task, w.scene) for w in split.windows] == [("open_drawer", "A"), ("turn_on_led", "A")]
    f = split.frame(split.windows[0].start, ("rgb_static", "rgb_gripper", "robot_obs", "scene_obs"))
    assert f["rgb_static"].shape == (200, 200, 3) and f["rgb_gripper"].shape == (84, 84, 3)
    assert CalvinSplit(calvin_data / "validation").windows[0].scene == "D"


def test_a_look_alike_data_set_is_refused_in_calvin_env_and_the_other_way(calvin_data, tmp_path, capsys):
    from policy.eval import main

    with pytest.raises(SystemExit) as e:
        main(["--env", "calvin-like", "--data", str(calvin_data), "--segmenter", "hsv", "--routing", "task",
              "--tasks", "turn_on_led", "--episodes", "1", "--out", str(tmp_path / "a")])
    assert e.value.code == 2 and "recorded in calvin but --env is calvin-like" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["--env", "calvin", "--data", str(tmp_path / "missing"), "--segmenter", "hsv", "--routing", "task",
              "--episodes", "1", "--out", str(tmp_path / "b")])
    assert e.value.code == 2 and "sim.demos.collect --env calvin" in capsys.readouterr().err
    assert not (tmp_path / "missing").exists()


def test_the_oracle_index_of_a_calvin_data_set_is_rendered_in_calvin_env(calvin_data, tmp_path):
    from policy.index import build_index

    index = build_index(calvin_data, "oracle", workers=1, cache=tmp_path / "index", quiet=True)
    (w,) = [w for w in index.windows if w.task == "turn_on_led"]
    assert w.scene == "A"
    area = np.load(index.folder / "static_area.npy")
    # the button is seen in (nearly) every frame of the window, at its size in CALVIN's 200 x 200 view
    assert (area[w.row:w.row + w.length] > 20).mean() > 0.9


def test_a_folder_in_calvins_exact_layout_runs_in_calvin_env_d(calvin_data, tmp_path):
    """Real CALVIN data has no manifest: a copy of ours without one stands in for task_ABC_D."""
    import shutil

    from policy.eval import main

    real = tmp_path / "task_ABC_D"
    shutil.copytree(calvin_data, real)
    for split in ("training", "validation"):
        (real / split / "manifest.json").unlink()
    out = tmp_path / "run"
    assert main(["--env", "calvin", "--data", str(real), "--segmenter", "oracle", "--routing", "task", "--tasks",
                 "turn_on_led", "--episodes", "1", "--workers", "1", "--out", str(out)]) == 0
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(rows) == 1 and rows[0]["tasks"] == ["turn_on_led"]
    config = json.loads((out / "config.json").read_text())
    assert config["env"] == "calvin" and config["scene"] == "D"


def test_demonstration_frames_of_a_calvin_data_set_are_rerendered_in_calvin_env(calvin_data):
    from segmenters.tools.renders import demo_states
    from sim.dataset import CalvinSplit
    from sim.parts import PART_IDS

    rs = demo_states(calvin_data, "A", 4, seed=0)
    assert rs.rgb_static.shape == (4, 200, 200, 3) and rs.seg_gripper.shape == (4, 84, 84)
    assert sum((s == PART_IDS["button"]).any() for s in rs.seg_static) >= 3  # CALVIN's button, in our part ids
    split = CalvinSplit(calvin_data / "training")
    stored = [split.frame(i, ("rgb_static",))["rgb_static"] for i in range(len(split))]
    # (nearly) the pictures the collector stored: the state is re-rendered in the simulator that recorded it
    # (the fingers and the lamps are set from the stored vectors, so a few pixels may differ)
    diff = min(np.abs(rs.rgb_static[0].astype(int) - im).mean() for im in stored)
    assert diff < 2.0, diff


def test_a_calvin_data_set_can_store_its_part_ids_for_the_oracle_index(calvin_data, tmp_path):
    """--segmentation in calvin_env: the same recording (the tiny set's turn_on_led in A, same seed),
    its part ids stored; the oracle's index read from them agrees with the one rendered again."""
    from policy.index import build_index
    from sim.dataset import CalvinSplit
    from sim.demos.collect import main

    out = tmp_path / "seg"
    assert main(["--env", "calvin", "--out", str(out), "--preset", "tiny", "--tasks", "turn_on_led", "--val-per-task",
                 "0", "--workers", "1", "--no-embed", "--segmentation"]) == 0
    a, b = CalvinSplit(calvin_data / "training"), CalvinSplit(out / "training")
    (wa,) = a.windows_for("turn_on_led")
    (wb,) = b.windows_for("turn_on_led")
    assert wa.end - wa.start == wb.end - wb.start
    for i in (0, wb.end - wb.start):
        fa, fb = a.frame(wa.start + i), b.frame(wb.start + i)
        np.testing.assert_array_equal(fa["rgb_static"], fb["rgb_static"])  # segmentation changes no picture
        assert fb["seg_static"].shape == (200, 200) and fb["seg_gripper"].shape == (84, 84)
    rendered = build_index(calvin_data, "oracle", tasks=["turn_on_led"], workers=1, cache=tmp_path / "i", quiet=True)
    stored = build_index(out, "oracle", workers=1, cache=tmp_path / "i", quiet=True)
    (ra,) = [w for w in rendered.windows if w.task == "turn_on_led"]
    (sa,) = [w for w in stored.windows if w.task == "turn_on_led"]
    for view in ("static", "gripper"):
        x = np.load(rendered.folder / f"{view}_bits.npy")[ra.row:ra.row + ra.length]
        y = np.load(stored.folder / f"{view}_bits.npy")[sa.row:sa.row + sa.length]
        inter = np.unpackbits((x & y).view(np.uint8)).sum()
        union = np.unpackbits((x | y).view(np.uint8)).sum()
        assert union > 0 and inter / union > 0.95, (view, inter / union)
