"""The oracle: ground-truth masks from the simulator's part ids (privileged)."""

from __future__ import annotations

import numpy as np
import pytest

from segmenters import OBJECTS, Query, get_segmenter


@pytest.fixture(scope="module")
def frames():
    from segmenters.tools.renders import load_renders

    return load_renders(["A", "D"], 10, seed=7)


def test_oracle_matches_the_simulators_ids(frames):
    from sim.parts import PART_IDS

    seg = get_segmenter("oracle")
    seen = set()
    for view in ("static", "gripper"):
        for i in range(len(frames)):
            ids = frames.seg(view)[i]
            for obj in OBJECTS:
                mask = seg.segment(frames.rgb(view)[i], view, Query(obj), {"seg": ids})
                assert np.array_equal(mask, ids == PART_IDS[obj]), (view, i, obj)
                if mask.any():
                    seen.add((view, obj))
    # the render set shows every object in the static view and most in the gripper view
    assert {o for v, o in seen if v == "static"} == set(OBJECTS)
    assert len({o for v, o in seen if v == "gripper"}) >= 7


def test_oracle_on_a_live_environment_observation():
    """The environment's seg_* observations are what the oracle reads."""
    import gymnasium as gym

    import sim  # noqa: F401  (registers the environments)

    env = gym.make("CalvinLike-C-v0", segmentation=True)
    try:
        obs, _ = env.reset(seed=3)
        seg = get_segmenter("oracle")
        mask = seg.segment(obs["rgb_static"], "static", Query.for_task("open_drawer"), {"seg": obs["seg_static"]})
        assert mask.sum() > 20 and mask.dtype == bool
    finally:
        env.close()


def test_dilate_grows_the_ground_truth(frames):
    exact = get_segmenter("oracle")
    grown = get_segmenter("oracle", dilate=1)
    ids = frames.seg_static[0]
    a = exact.segment(frames.rgb_static[0], "static", Query("drawer_handle"), {"seg": ids})
    b = grown.segment(frames.rgb_static[0], "static", Query("drawer_handle"), {"seg": ids})
    assert a.any() and (b & a).sum() == a.sum() and b.sum() > a.sum()
    assert grown.identity() == {"name": "oracle", "dilate": 1}


def test_oracle_rejects_non_integer_ids():
    seg = get_segmenter("oracle")
    with pytest.raises(ValueError, match="extras\\['seg'\\] must hold integer part ids, got dtype float64"):
        seg.segment(np.zeros((8, 8, 3), np.uint8), "static", Query("led"), {"seg": np.zeros((8, 8))})
