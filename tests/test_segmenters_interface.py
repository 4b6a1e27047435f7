"""The Segmenter contract, the registry, and the errors for bad input, for every registered backend."""

from __future__ import annotations

import numpy as np
import pytest

from segmenters import (OBJECTS, Option, Query, Requirements, Segmenter, describe, from_spec, get_segmenter,
                        list_segmenters, register)
from segmenters import registry
from segmenters.registry import parse_spec


@pytest.fixture(scope="module")
def frames():
    """Ten rendered states per scene of A and D, one per aim (cached on disk after the first run)."""
    from segmenters.tools.renders import load_renders

    return load_renders(["A", "D"], 10, seed=7)


def test_registry_lists_the_backends():
    names = list_segmenters()
    assert {"hsv", "oracle", "fastsam", "grounded"} <= set(names) and names == sorted(names)
    assert all(isinstance(get_segmenter(n), Segmenter) for n in names)


def test_unknown_segmenter_lists_the_choices():
    with pytest.raises(ValueError, match=r"unknown segmenter 'fsam'; choose one of: .*hsv, oracle"):
        get_segmenter("fsam")


def test_unknown_option_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown option\(s\) 'threshold' for segmenter 'hsv'; valid options: "
                                         r"params \(str.*positional \(bool, default True\)"):
        get_segmenter("hsv", threshold=3)
    with pytest.raises(ValueError, match=r"unknown option\(s\) 'foo' for segmenter 'oracle'; valid options: dilate"):
        get_segmenter("oracle", foo=1)


def test_bad_option_values_are_named():
    with pytest.raises(ValueError, match="hsv: option positional='maybe' is not a bool"):
        get_segmenter("hsv", positional="maybe")
    with pytest.raises(ValueError, match="option dilate must be a int, got float 1.5"):
        get_segmenter("oracle", dilate=1.5)
    with pytest.raises(ValueError, match="oracle: option dilate=-1 must be >= 0"):
        get_segmenter("oracle", dilate=-1)
    with pytest.raises(ValueError, match="hsv params file '/nonexistent.json' does not exist"):
        get_segmenter("hsv", params="/nonexistent.json")


def test_cli_specs_parse_and_coerce():
    assert parse_spec("hsv:positional=false:context=0") == ("hsv", {"positional": "false", "context": "0"})
    seg = from_spec("hsv:positional=false")
    assert seg.settings["positional"] is False and seg.label() == "hsv [positional=False]"
    assert from_spec("oracle:dilate=2").settings["dilate"] == 2
    with pytest.raises(ValueError, match="bad segmenter spec 'hsv:positional': expected NAME"):
        parse_spec("hsv:positional")


def test_describe_lists_options_and_requirements():
    text = describe("oracle")
    assert "dilate (int, default 0)" in text and "PRIVILEGED" in text and "per-image inputs: seg" in text
    assert "device cpu" in describe("hsv")


def test_privileged_label():
    assert get_segmenter("oracle").label() == "oracle (privileged)"
    assert get_segmenter("hsv").label() == "hsv"


@pytest.mark.parametrize("name", ["hsv", "oracle"])
def test_contract_shape_dtype_and_batched_equals_looped(frames, name):
    seg = get_segmenter(name)
    for view in ("static", "gripper"):
        rgb, ids = frames.rgb(view), frames.seg(view)
        for obj in OBJECTS:
            q = Query(obj)
            looped = np.stack([seg.segment(rgb[i], view, q, {"seg": ids[i]}) for i in range(len(rgb))])
            batched = seg.segment_batch(rgb, view, q, {"seg": ids})
            assert looped.dtype == bool and looped.shape == ids.shape
            assert batched.dtype == bool and np.array_equal(batched, looped), (name, view, obj)


@pytest.mark.parametrize("name", ["hsv", "oracle"])
def test_empty_mask_when_the_object_is_not_in_view(name):
    """A block parked far off the desk is in neither view: an all-False mask."""
    from sim import state as S
    from sim.world import DeskWorld
    from tests.sim_helpers import base_scene_obs

    w = DeskWorld("B")
    try:
        scene = base_scene_obs(w)
        scene[S.block_slice("pink")] = [1.5, 1.5, 0.02, 0, 0, 0]
        w.set_state(w.neutral_robot_obs, scene)
        seg = get_segmenter(name)
        views = (("static", w.render_static(segmentation=True)), ("gripper", w.render_gripper(segmentation=True)))
        for view, out in views:
            mask = seg.segment(out["rgb"], view, Query("pink_block"), {"seg": out["seg"]})
            assert mask.shape == out["seg"].shape and not mask.any()
        red = seg.segment(w.render_static(segmentation=True)["rgb"], "static", Query("red_block"),
                          {"seg": w.render_static(segmentation=True)["seg"]})
        assert red.sum() > 50  # the red block on the table is found
    finally:
        w.close()


@pytest.mark.parametrize("name", ["hsv", "oracle"])
def test_bad_images_are_named(name):
    seg = get_segmenter(name)
    q = Query("red_block")
    ok = np.zeros((84, 84, 3), np.uint8)
    extras = {"seg": np.zeros((84, 84), np.uint8)}
    with pytest.raises(ValueError, match=r"gripper image must have shape \(H, W, 3\) \(RGB\), got shape \(84, 84\)"):
        seg.segment(np.zeros((84, 84), np.uint8), "gripper", q, extras)
    with pytest.raises(ValueError, match=r"got shape \(84, 84, 4\)"):
        seg.segment(np.zeros((84, 84, 4), np.uint8), "gripper", q, extras)
    with pytest.raises(ValueError, match="static image must have dtype uint8, got float32"):
        seg.segment(ok.astype(np.float32), "static", q, extras)
    with pytest.raises(ValueError, match="unknown view 'wrist'; choose one of: static, gripper"):
        seg.segment(ok, "wrist", q, extras)
    with pytest.raises(ValueError, match="image must be a numpy array, got list"):
        seg.segment(ok.tolist(), "static", q, extras)
    with pytest.raises(ValueError, match=r"must have shape \(N, H, W, 3\)"):
        seg.segment_batch(ok, "gripper", q, extras)
    with pytest.raises(ValueError, match="query must be a segmenters.Query, got str"):
        seg.segment(ok, "gripper", "red_block", extras)


def test_query_validation():
    with pytest.raises(ValueError, match="unknown object 'green_block'; choose one of: red_block"):
        Query("green_block")
    with pytest.raises(ValueError, match="unknown task 'fly'"):
        Query("red_block", task="fly")
    assert Query.for_task("open_drawer", "open the drawer") == Query("drawer_handle", "open the drawer", "open_drawer")
    assert Query.for_task("place_in_slider", block="blue_block").object == "blue_block"


def test_oracle_needs_its_ground_truth_extras():
    seg = get_segmenter("oracle")
    img = np.zeros((84, 84, 3), np.uint8)
    with pytest.raises(ValueError, match=r"segmenter 'oracle' needs extras 'seg'.*got none"):
        seg.segment(img, "gripper", Query("button"))
    with pytest.raises(ValueError, match=r"extras\['seg'\] must have shape \(84, 84\) to match the image, "
                                         r"got \(200, 200\)"):
        seg.segment(img, "gripper", Query("button"), {"seg": np.zeros((200, 200), np.uint8)})


class _Everything(Segmenter):
    """A toy backend: the whole image is the object."""

    name = "everything"
    options = (Option("invert", bool, False, "give the empty mask instead"),)
    requirements = Requirements()

    def _segment(self, image, view, query, extras):
        return np.full(image.shape[:2], not self.settings["invert"])


def test_a_new_backend_registers_by_name():
    register("everything", _Everything)
    try:
        assert "everything" in list_segmenters()
        seg = get_segmenter("everything", invert="true")
        assert not seg.segment(np.zeros((5, 7, 3), np.uint8), "static", Query("button")).any()
        batch = get_segmenter("everything").segment_batch(np.zeros((3, 5, 7, 3), np.uint8), "static", Query("led"))
        assert batch.shape == (3, 5, 7) and batch.all()
        with pytest.raises(ValueError, match="already registered"):
            register("everything", _Everything)
    finally:
        registry._REGISTRY.pop("everything", None)


def test_a_backend_breaking_the_contract_is_caught():
    class Bad(_Everything):
        name = "bad"

        def _segment(self, image, view, query, extras):
            return np.ones(image.shape[:2], np.uint8)

    with pytest.raises(RuntimeError, match="segmenter 'bad' returned a uint8 mask"):
        Bad().segment(np.zeros((4, 4, 3), np.uint8), "static", Query("led"))
