"""hsv on rendered scenes (A-C, and D held out), its parameter file, and its filters."""

from __future__ import annotations

import json

import numpy as np
import pytest

from segmenters import OBJECTS, Query, get_segmenter
from segmenters.hsv import DEFAULT_PARAMS, HSVParams
from segmenters.metrics import score_masks
from sim.parts import PART_IDS as SIM_PART_IDS

# Macro mean IoU over objects (frames with the object in view) on this test's renders (10 states
# per scene, seed 7) with segmenters/hsv_params.json, measured after the switch redesign (knob on a
# longer rod, sliding up and toward the robot): A-C static 0.971, gripper 0.904; D static 0.982,
# gripper 0.740. The floors leave a margin of about 0.1 (a few frames per object here;
# results/segmentation.md has the benchmark's numbers on 80 states per scene).
FLOORS = {("A-C", "static"): 0.87, ("A-C", "gripper"): 0.80, ("D", "static"): 0.88, ("D", "gripper"): 0.64}
BLOCK_FLOOR = 0.99  # every block, either view, either group: measured 1.00


@pytest.fixture(scope="module")
def frames():
    from segmenters.tools.renders import load_renders

    return load_renders(["A", "B", "C", "D"], 10, seed=7)


def _scores(frames, scenes, view):
    seg = get_segmenter("hsv")
    sel = np.isin(frames.scene, scenes)
    rgb, ids = frames.rgb(view)[sel], frames.seg(view)[sel]
    return {obj: score_masks(seg.segment_batch(rgb, view, Query(obj)), ids == SIM_PART_IDS[obj])[0] for obj in OBJECTS}


def _macro(scores):
    vals = [s.iou for s in scores.values() if s.iou is not None]
    return float(np.mean(vals))


@pytest.mark.parametrize("group, scenes", [("A-C", ["A", "B", "C"]), ("D", ["D"])])
@pytest.mark.parametrize("view", ["static", "gripper"])
def test_hsv_iou_above_the_measured_floor(frames, group, scenes, view):
    scores = _scores(frames, scenes, view)
    assert _macro(scores) >= FLOORS[(group, view)], (
        f"hsv IoU {_macro(scores):.3f} < floor {FLOORS[(group, view)]} ({group}, {view}); per object: "
        f"{ {o: s.iou for o, s in scores.items()} }. If the simulator's look changed, re-fit: python -m "
        f"segmenters.tools.hsv_fit --search --write segmenters/hsv_params.json, re-run the benchmark and re-measure "
        f"these floors (segmenters/README.md)")
    for block in ("red_block", "blue_block", "pink_block"):
        assert scores[block].iou >= BLOCK_FLOOR and scores[block].false_positive_rate in (0.0, None), block


def test_params_file_errors_name_the_key(tmp_path):
    data = json.loads(DEFAULT_PARAMS.read_text())
    bad = json.loads(json.dumps(data))
    del bad["objects"]["switch"]
    with pytest.raises(ValueError, match="no rules for object 'switch'"):
        HSVParams.from_dict(bad, "p.json")
    bad = json.loads(json.dumps(data))
    bad["objects"]["led"]["static"] = {"hsv": [[[0, 0, 0], [200, 255, 255]]]}
    with pytest.raises(ValueError, match=r"p.json: objects.led.static.hsv: channel H range 0..200 must be integers "
                                         r"with 0 <= low <= high <= 179"):
        HSVParams.from_dict(bad, "p.json")
    bad = json.loads(json.dumps(data))
    bad["objects"]["button"]["gripper"] = {"hsv": [[[0, 0, 0], [9, 9, 9]]], "blur": 3}
    with pytest.raises(ValueError, match="objects.button.gripper: unknown key.*blur; valid: hsv, rows, cols"):
        HSVParams.from_dict(bad, "p.json")
    bad = json.loads(json.dumps(data))
    bad["objects"]["button"]["gripper"] = {"hsv": [[[0, 0, 0], [9, 9, 9]]], "rows": [0.6, 0.2]}
    with pytest.raises(ValueError, match=r"rows: expected \[low, high\] fractions with 0 <= low < high <= 1"):
        HSVParams.from_dict(bad, "p.json")
    bad = json.loads(json.dumps(data))
    bad["task_filters"] = {"open_door": {"static": {"rows": [0, 0.5]}}}
    with pytest.raises(ValueError, match="task_filters has unknown task 'open_door'"):
        HSVParams.from_dict(bad, "p.json")
    path = tmp_path / "broken.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match="is not valid JSON"):
        get_segmenter("hsv", params=str(path))


def test_a_params_file_is_an_option(tmp_path):
    """A copy with the red range emptied finds no red: the file, not the code, holds the numbers."""
    data = json.loads(DEFAULT_PARAMS.read_text())
    for view in ("static", "gripper"):
        data["objects"]["red_block"][view] = {"hsv": [[[90, 0, 0], [90, 0, 0]]]}
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data))
    from segmenters.tools.renders import load_renders

    f = load_renders(["A"], 10, seed=7)
    q = Query("red_block")
    assert get_segmenter("hsv").segment_batch(f.rgb_static, "static", q).any()
    seg = get_segmenter("hsv", params=str(path))
    assert not seg.segment_batch(f.rgb_static, "static", q).any()
    assert seg.identity()["params_digest"] != get_segmenter("hsv").identity()["params_digest"]


def test_task_filter_keeps_only_the_table_for_push_into_drawer():
    """A block in the open drawer is found for lift_*_drawer but filtered out for push_into_drawer."""
    from sim import state as S
    from sim.world import DeskWorld
    from tests.sim_helpers import base_scene_obs, drawer_pose

    w = DeskWorld("A")
    try:
        scene = base_scene_obs(w)
        scene[S.DRAWER] = 0.2
        scene[S.block_slice("blue")] = drawer_pose(w, "blue", 0.2)
        w.set_state(w.neutral_robot_obs, scene)
        rgb = w.render_static()["rgb"]
    finally:
        w.close()
    seg = get_segmenter("hsv")
    in_drawer = seg.segment(rgb, "static", Query("blue_block", task="lift_blue_block_drawer"))
    assert in_drawer.sum() > 30
    assert not seg.segment(rgb, "static", Query("blue_block", task="push_into_drawer")).any()
    # the red block on the table stays for push_into_drawer; turning task filters off keeps the drawer block
    assert seg.segment(rgb, "static", Query("red_block", task="push_into_drawer")).sum() > 30
    loose = get_segmenter("hsv", task_filters=False)
    assert np.array_equal(loose.segment(rgb, "static", Query("blue_block", task="push_into_drawer")), in_drawer)


def test_positional_filters_separate_the_grey_handles(frames):
    """Colour alone cannot tell the drawer handle from the slider handle and the switch (same grey)."""
    f = frames.subset(frames.scene == "B")
    q = Query("drawer_handle")
    gt = f.seg_static == SIM_PART_IDS["drawer_handle"]
    with_pos = score_masks(get_segmenter("hsv").segment_batch(f.rgb_static, "static", q), gt)[0]
    colour_only = score_masks(get_segmenter("hsv", positional=False).segment_batch(f.rgb_static, "static", q), gt)[0]
    assert with_pos.iou > 0.9 and colour_only.iou < with_pos.iou - 0.2


def _with_preprocess(pre: dict, tmp_path, name="robust.json"):
    data = json.loads(DEFAULT_PARAMS.read_text())
    data["preprocess"] = pre
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_preprocess_errors_name_the_key(tmp_path):
    ref = {"static": [120.0, 110.0, 100.0], "gripper": [90.0, 80.0, 70.0]}
    for pre, match in [({"white_balance": "retinex"}, "white_balance: unknown 'retinex'; choose one of: none"),
                       ({"median": 4}, "median: 4 must be 0 or an odd aperture"),
                       ({"white_balance": "gray_world"}, "reference: white_balance 'gray_world' needs the mean"),
                       ({"white_balance": "gray_world", "reference": {**ref, "static": [1, 2]}}, "reference.static"),
                       ({"gamma": 2}, "expected an object with keys white_balance, reference, median")]:
        with pytest.raises(ValueError, match=match):
            HSVParams.load(_with_preprocess(pre, tmp_path))


def test_preprocess_undoes_a_colour_cast_and_sensor_noise(frames, tmp_path):
    """On A-C renders under a channel gain and salt noise, gray_world + a median filter win back much of the
    clean IoU; with no preprocessing the default is unchanged (the shipped file has none)."""
    from segmenters.hsv import Preprocess

    assert not HSVParams.load().preprocess.active
    sel = np.isin(frames.scene, ["A", "B", "C"])
    rgb, ids = frames.rgb("static")[sel], frames.seg("static")[sel]
    ref = {v: [float(c) for c in frames.rgb(v)[sel].reshape(-1, 3).mean(axis=0)] for v in ("static", "gripper")}
    rng = np.random.default_rng(0)
    cast = np.clip(rgb.astype(np.float32) * np.array([1.25, 1.0, 0.8], np.float32), 0, 255).astype(np.uint8)
    salt = rng.random(cast.shape[:3]) < 0.03
    cast[salt] = 255
    pre = Preprocess.from_dict({"white_balance": "gray_world", "reference": ref, "median": 3}, "test")
    back = np.stack([pre.apply(im, "static") for im in cast])
    assert np.abs(back.reshape(-1, 3).mean(0) - np.array(ref["static"])).max() < 8.0
    robust_file = _with_preprocess({"white_balance": "gray_world", "reference": ref, "median": 3}, tmp_path)
    plain, robust = get_segmenter("hsv"), get_segmenter("hsv", params=str(robust_file))
    assert robust.identity()["params_digest"] != plain.identity()["params_digest"]

    def macro(seg, images):
        return _macro({o: score_masks(seg.segment_batch(images, "static", Query(o)), ids == SIM_PART_IDS[o])[0]
                       for o in OBJECTS})

    clean, broken, fixed = macro(plain, rgb), macro(plain, cast), macro(robust, cast)
    assert broken < clean - 0.2  # the cast and the noise break the thresholds...
    assert fixed > broken + 0.25  # ...and the preprocessing wins much of it back (measured 0.29 -> 0.68; clean 0.97)


@pytest.mark.slow
def test_hsv_robust_chooses_on_training_scenes_and_writes_a_params_file(tiny, tmp_path, monkeypatch):
    from segmenters.tools import hsv_robust

    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(hsv_robust, "MEDIANS", (0, 3))
    out, params = tmp_path / "rand.md", tmp_path / "robust.json"
    assert hsv_robust.main(["--scenes", "A", "--n", "2", "--data", str(root), "--write", str(params),
                            "--out", str(out)]) == 0
    text = out.read_text()
    assert (sum(line.startswith("|") and "median=" in line for line in text.splitlines()) == 6
            and "(chosen)" in text and "segmenters.tools.hsv_robust" in text)
    report = json.loads((tmp_path / "randomization_hsv.json").read_text())
    if report["chosen"] == "white_balance=none, median=0":  # the plain thresholds: no variant is written
        assert not params.exists() and "no light-invariant variant is written" in text
    else:
        chosen = HSVParams.load(params)
        assert report["chosen"] == f"white_balance={chosen.preprocess.white_balance}, median={chosen.preprocess.median}"
    assert max(r["scores"]["mean"] for r in report["rows"]) == next(
        r["scores"]["mean"] for r in report["rows"] if r["name"] == report["chosen"])
    with pytest.raises(SystemExit):
        hsv_robust.main(["--scenes", "A,D", "--out", str(out)])


@pytest.mark.parametrize("name", ["hsv_params.json", "hsv_params_paper.json", "hsv_params_calvin.json"])
def test_every_shipped_params_file_loads(name):
    params = HSVParams.load(DEFAULT_PARAMS.with_name(name))
    assert set(o for o, _ in params.rules) == set(OBJECTS) and not params.preprocess.active
