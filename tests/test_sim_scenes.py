"""Scenes: every built-in scene builds and renders; scenes are data; bad scene input is a clear error."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.desk import SHELF_Y
from sim.parts import PART_IDS
from sim.scene_spec import BUILTIN_DIR, list_scenes, load_scene
from sim.world import DeskWorld


@pytest.mark.parametrize("name", ["A", "B", "C", "D"])
def test_scene_builds_and_renders_both_views(name):
    w = DeskWorld(name)
    try:
        for _ in range(25):  # move the arm aside: in some scenes it hides the switch at the neutral pose
            w.step(np.array([0.3, -0.4, 0.8, np.pi, 0.0, np.pi / 2, 1.0]), "absolute")
        st = w.render_static(segmentation=True, depth=True)
        gr = w.render_gripper(segmentation=True, depth=True)
        assert st["rgb"].shape == (200, 200, 3) and st["rgb"].dtype == np.uint8
        assert gr["rgb"].shape == (84, 84, 3) and gr["rgb"].dtype == np.uint8
        assert st["depth"].shape == (200, 200) and st["depth"].dtype == np.float32
        assert gr["depth"].shape == (84, 84) and gr["depth"].dtype == np.float32
        assert st["seg"].shape == (200, 200) and st["seg"].dtype == np.uint8
        assert st["rgb"].std() > 10  # an image, not a blank frame
        # the whole desk is in the static view: every part a task can be about is visible
        for part in ("drawer_handle", "slider_handle", "button", "switch", "led", "lightbulb", "robot", "desk"):
            assert (st["seg"] == PART_IDS[part]).sum() > 0, part
    finally:
        w.close()


def test_scenes_differ_as_calvin_table_says():
    a, d = load_scene("A"), load_scene("D")
    assert (a.button_x, a.switch_x, a.slider_x, a.drawer_x) == (-0.28, 0.30, -0.10, 0.10)
    assert (d.button_x, d.switch_x, d.slider_x, d.drawer_x) == (-0.12, 0.30, -0.10, 0.18)
    assert a.block_extent("pink") == (0.04, 0.04, 0.04) and d.block_extent("pink") == (0.08, 0.04, 0.04)
    assert load_scene("B").slider_range == 0.304 and load_scene("C").slider_range == 0.24
    assert load_scene("C").drawer_texture != load_scene("C").desk_texture  # dark drawer and slider


def test_composite_static_render_equals_direct_render():
    w = DeskWorld("B")
    try:
        obs = w.scene_obs()
        obs[0], obs[1], obs[5] = 0.2, 0.15, 1.0
        obs[6:9] = [0.0, -0.12, 0.46]
        obs[12:15] = [0.1, -0.12, 0.46]
        obs[18:21] = [w.scene.slider_compartments()[0], SHELF_Y, 0.48]
        w.set_state(w.neutral_robot_obs, obs)
        for _ in range(3):
            w.step(np.array([0.5, 0.3, -0.2, 0, 0, 0, 1.0]))
        fast = w.render_static(segmentation=True)
        direct = w.render_static(segmentation=True, composite=False)
        assert (fast["rgb"] == direct["rgb"]).all(-1).mean() > 0.999
        assert (fast["seg"] == direct["seg"]).mean() > 0.999
    finally:
        w.close()


@pytest.mark.parametrize("shift", [None, "distractors"])
def test_the_desk_layer_gives_the_two_layer_composite_bit_for_bit(shift):
    from sim.cameras import CompositeStaticCamera

    w = DeskWorld("B", shift)
    two = CompositeStaticCamera(w, desk_layer=False)
    try:
        assert w.static_composite.desk_layer
        renders = 0
        for k, (slider, drawer, switch, led) in enumerate([(0.0, 0.0, 0.0, 0.0), (0.2, 0.15, 0.088, 1.0),
                                                           (0.1, 0.22, 0.0, 1.0)]):
            obs = w.scene_obs()
            obs[0], obs[1], obs[3], obs[5] = slider, drawer, switch, led
            w.set_state(w.neutral_robot_obs, obs)
            for i in range(6):
                w.step(np.array([0.4, 0.3 - 0.1 * k, -0.5, 0, 0, 0.05 * i, 1.0]))
                key = w.static_composite._mid_key
                fast = w.render_static(segmentation=i % 2 == 0, depth=True)
                renders += w.static_composite._mid_key != key
                slow = two.render(segmentation=i % 2 == 0, depth=True)
                for name in slow:
                    assert np.array_equal(fast[name], slow[name]), (k, i, name)
        assert renders < 18 // 2  # the desk's parts are rendered again only when they have changed
    finally:
        two.close()
        w.close()


@pytest.mark.parametrize("shift", [None, "distractors"])
def test_mirrored_gripper_render_equals_the_physics_clients(shift):
    w = DeskWorld("B", shift)
    try:
        obs = w.scene_obs()
        obs[0], obs[1], obs[5] = 0.2, 0.15, 1.0  # slider, drawer open, LED on
        w.set_state(w.neutral_robot_obs, obs)
        for k in range(12):
            w.step(np.array([0.4, 0.2, -0.6, 0.08 * k, 0, 0, 1.0 if k < 8 else -1.0]))
            fast = w.render_gripper(segmentation=True, depth=True)
            slow = w.render_gripper(segmentation=True, depth=True, mirror=False)
            for key in ("rgb", "seg", "depth"):
                assert np.array_equal(fast[key], slow[key]), (k, key)
    finally:
        w.close()


def test_a_scene_e_is_added_by_data_alone(tmp_path, monkeypatch):
    data = json.loads((BUILTIN_DIR / "D.json").read_text())
    data.update(name="E", button_x=0.2, block_sizes={"red": "big", "blue": "middle", "pink": "small"})
    (tmp_path / "E.json").write_text(json.dumps(data))
    monkeypatch.setenv("SIM_SCENE_PATH", str(tmp_path))
    assert "E" in list_scenes()
    w = DeskWorld("E")
    try:
        assert w.scene.block_extent("red") == (0.08, 0.04, 0.04)
        assert w.render_static()["rgb"].shape == (200, 200, 3)
    finally:
        w.close()
    assert load_scene(str(tmp_path / "E.json")).button_x == 0.2


def test_unknown_scene_names_the_choices():
    with pytest.raises(ValueError, match=r"unknown scene 'Z'; choose one of: A, B, C, D"):
        load_scene("Z")


@pytest.mark.parametrize("change, message", [
    ({"block_sizes": {"red": "huge", "blue": "small", "pink": "big"}},
     r"block_sizes.red is 'huge'; choose one of: small, middle, big"),
    ({"button_x": 2.0}, r"button_x=2.0 is off the desk"),
    ({"slider_range": 0.9}, r"slider_range=0.9 outside"),
])
def test_bad_scene_file_is_a_clear_error(tmp_path, change, message):
    data = json.loads((BUILTIN_DIR / "A.json").read_text())
    data.update(change)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=message):
        load_scene(str(path))


def test_scene_file_missing_key_is_named(tmp_path):
    data = json.loads((BUILTIN_DIR / "A.json").read_text())
    del data["slider_x"]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="missing key.*slider_x"):
        load_scene(str(path))
