"""Visual shifts as data (sim.shift_spec): the built-in files, their effect on the live cameras, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.shift_spec import CLEAN, SEVERITIES, Shift, list_shifts, load_shift

BUILTIN = ("ambient", "camera_pose", "defocus", "distractors", "gain", "jpeg", "light", "motion_blur", "noise",
           "shadows", "textures", "white_balance")


@pytest.fixture(scope="module")
def state():
    from sim.start_states import random_scene_obs
    from sim.world import DeskWorld

    w = DeskWorld("D")
    try:
        return w.neutral_robot_obs, random_scene_obs(w.scene, np.random.default_rng(3))
    finally:
        w.close()


def observe(shift, state, seed=0):
    from sim.env import CalvinLikeEnv

    env = CalvinLikeEnv("D", action_mode="mixed", shift=shift)
    try:
        obs, _ = env.reset(seed=seed, options={"robot_obs": state[0], "scene_obs": state[1]})
        return obs
    finally:
        env.close()


def test_every_builtin_shift_loads_at_both_severities():
    assert set(BUILTIN) | {CLEAN} <= set(list_shifts())
    for name in BUILTIN:
        low, high = load_shift(f"{name}:1"), load_shift(name)
        assert (low.severity, high.severity) == ("1", "2") and low.settings != high.settings and low.description
        assert high.label == f"{name}:2" and not high.clean
    assert load_shift(None).clean and load_shift("clean") == Shift() and load_shift(Shift()).label == "clean"


@pytest.mark.parametrize("spec, message", [
    ("fog", "unknown shift 'fog'; choose one of: ambient, camera_pose"),
    ("noise:3", "severity '3'; choose one of: 1, 2"),
    ("missing.json", "shift file missing.json does not exist"),
])
def test_bad_shift_names_are_clear_errors(spec, message):
    with pytest.raises(ValueError, match=message):
        load_shift(spec)


def test_a_shift_file_of_ones_own_through_the_path_or_the_environment(tmp_path, monkeypatch):
    f = tmp_path / "rainy.json"
    f.write_text(json.dumps({"name": "rainy", "description": "x",
                             "severities": {"1": {"gain": 0.9}, "2": {"gain": 0.8}}}))
    assert load_shift(f"{f}:1").settings == {"gain": 0.9} and load_shift(str(f)).settings == {"gain": 0.8}
    monkeypatch.setenv("SIM_SHIFT_PATH", str(tmp_path))
    assert "rainy" in list_shifts() and load_shift("rainy:1").source == str(f)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"name": "bad", "severities": {"1": {"fog": 1}, "2": {}}}))
    with pytest.raises(ValueError, match=r"unknown setting\(s\) fog; valid: light, white_balance"):
        load_shift(f"{bad}:1")
    bad.write_text(json.dumps({"name": "bad", "severities": {"1": {"jpeg_quality": 0}}}))
    with pytest.raises(ValueError, match="severities 2 missing"):
        load_shift(str(bad))
    bad.write_text(json.dumps({"name": "bad", "severities": {"1": {"blur": {"kind": "box", "size": 3}}, "2": {}}}))
    with pytest.raises(ValueError, match="blur: expected .*motion, defocus"):
        load_shift(f"{bad}:1")


@pytest.mark.slow
def test_shifts_change_the_live_images_more_at_severity_two(state):
    clean = observe(None, state)
    assert np.array_equal(observe("clean", state)["rgb_static"], clean["rgb_static"])
    for name in BUILTIN:
        d = []
        for sev in SEVERITIES:
            obs = observe(f"{name}:{sev}", state)
            d.append(float(np.abs(obs["rgb_static"].astype(int) - clean["rgb_static"]).mean()))
            assert np.array_equal(obs["robot_obs"], clean["robot_obs"])  # the physics is the scene's own
            assert np.array_equal(obs["scene_obs"], clean["scene_obs"])
        assert 0 < d[0] < d[1], (name, d)
    # the gripper camera rides on the hand: a moved static camera leaves it alone
    moved = observe("camera_pose", state)
    assert (np.array_equal(moved["rgb_gripper"], clean["rgb_gripper"])
            and not np.array_equal(moved["rgb_static"], clean["rgb_static"]))


def test_sensor_noise_is_seeded_by_the_episode(state):
    a, b, c = observe("noise:1", state, 5), observe("noise:1", state, 5), observe("noise:1", state, 6)
    assert np.array_equal(a["rgb_static"], b["rgb_static"]) and not np.array_equal(a["rgb_static"], c["rgb_static"])


def test_image_settings_do_what_they_say():
    img = np.full((8, 8, 3), 100, np.uint8)
    assert load_shift("gain").apply_image(img).max() == 45
    wb = Shift("x", "2", "", {"white_balance": [1.2, 1.0, 0.5]}).apply_image(img)
    assert tuple(wb[0, 0]) == (120, 100, 50)
    assert Shift().apply_image(img) is img
    jpeg = load_shift("jpeg").apply_image(np.random.default_rng(0).integers(0, 255, (32, 32, 3), dtype=np.uint8))
    assert jpeg.shape == (32, 32, 3) and jpeg.dtype == np.uint8


def test_distractors_stand_on_the_table_outside_every_contact_set_and_are_background_in_seg(state):
    from sim.world import DeskWorld

    w = DeskWorld("D", "distractors")
    try:
        w.set_state(*state)
        assert len(w.distractors) == 5
        for _ in range(10):
            w.step(np.array([0, 0, 0, 0, 0, 0, 1.0]))
        start = [w.p.getBasePositionAndOrientation(u)[0] for u in w.distractors]
        assert all(abs(p[2] - 0.44) < 0.06 for p in start)  # standing on the table top
        assert not any(set(w.contact_names(b)) & {"distractor", "floor"} for b in w.blocks.values())
        fast, direct = w.render_static(segmentation=True), w.render_static(segmentation=True, composite=False)
        assert np.array_equal(fast["rgb"], direct["rgb"])  # the composite mirrors them
        clean = DeskWorld("D")
        try:
            clean.set_state(*state)
            c = clean.render_static(segmentation=True)
            changed = (fast["rgb"] != c["rgb"]).any(-1)
            assert changed.sum() > 50 and (fast["seg"][changed & (c["seg"] == 0)] == 0).all()
        finally:
            clean.close()
    finally:
        w.close()


def test_the_shipped_layouts_are_the_generators_and_stay_within_what_a_to_d_span():
    from pathlib import Path

    from sim.scene_spec import load_scene
    from sim.tools.layouts import SWITCH_CLEARANCE, _spans, layout

    spans = _spans()
    files = sorted((Path(__file__).resolve().parents[1] / "sim" / "layouts").glob("L*.json"))
    assert len(files) >= 5
    for k, f in enumerate(files, start=1):
        assert json.loads(f.read_text()) == layout(k, 0, spans)  # python -m sim.tools.layouts made them
        s = load_scene(f)
        assert (spans["button_x"][0] <= s.button_x <= spans["button_x"][1]
                and abs(s.button_x - s.switch_x) >= SWITCH_CLEARANCE)
        assert spans["drawer_x"][0] <= s.drawer_x <= spans["drawer_x"][1] and s.switch_x in (0.3, -0.32)
        lo, hi = s.table_box[0]
        assert (all(lo <= x <= hi for x, _ in s.table_slots)
                and min(abs(lo - s.button_x), abs(hi - s.button_x)) >= 0.12 - 1e-9)
