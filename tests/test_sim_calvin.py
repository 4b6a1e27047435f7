"""The calvin_env backend (sim.calvin): CALVIN's own simulator behind our Gymnasium interface.

These tests need calvin_env (not on PyPI: pip install -e ../shared/third_party/calvin_env and its
requirements); without it they are skipped, saying why."""

from __future__ import annotations

import numpy as np
import pytest

from sim.calvin import calvin_missing
from policy import run_folder as rf

pytestmark = pytest.mark.skipif(calvin_missing() is not None, reason=f"calvin_env unavailable: {calvin_missing()}")


@pytest.fixture(scope="module")
def env():
    from sim.calvin import CalvinEnv

    e = CalvinEnv("D")
    yield e
    e.close()


def test_observations_are_calvins_cameras_and_states(env):
    obs, info = env.reset(seed=0, options={"symbolic": 5})
    assert obs["rgb_static"].shape == (200, 200, 3) and obs["rgb_gripper"].shape == (84, 84, 3)
    assert obs["rgb_static"].dtype == np.uint8 and obs["rgb_static"].std() > 10
    assert obs["robot_obs"].shape == (15,) and obs["scene_obs"].shape == (24,)
    assert info["backend"] == "calvin_env" and info["completed_tasks"] == []


def test_symbolic_states_use_calvins_geometry_and_are_seeded(env):
    from sim.start_states import symbolic_state

    for key in (0, 57, 191):
        st = symbolic_state(key)
        a = env.symbolic_scene_obs(key, np.random.default_rng(1))
        assert np.array_equal(a, env.symbolic_scene_obs(key, np.random.default_rng(1)))
        assert a[0] == (env._limits["base__slide"][1] if st.slider == "left" else 0.0)
        assert a[1] == (env._limits["base__drawer"][1] if st.drawer == "open" else 0.0)
        assert (a[4], a[5]) == (st.lightbulb, st.led)
        lo, hi = (np.asarray(v) for v in env.scene_cfg.surfaces["table"])
        for k, (color, place) in enumerate(st.blocks):
            xy = a[6 + 6 * k:8 + 6 * k]
            box = env.scene_cfg.surfaces[place]
            assert box[0][0] <= xy[0] <= box[1][0] and box[0][1] <= xy[1] <= box[1][1], (color, place)


def test_relative_and_absolute_actions_move_the_robot(env):
    obs, _ = env.reset(seed=0, options={"symbolic": 0})
    z0 = obs["robot_obs"][2]
    for _ in range(10):
        obs, *_ = env.step({"mode": "relative", "action": np.array([0, 0, -1.0, 0, 0, 0, 1])})
    assert obs["robot_obs"][2] < z0 - 0.05
    target = obs["robot_obs"][:6] + [0.05, 0, 0, 0, 0, 0]
    for _ in range(15):
        obs, *_ = env.step({"mode": "absolute", "action": np.array([*target, 1.0])})
    assert abs(obs["robot_obs"][0] - target[0]) < 0.01
    with pytest.raises(ValueError, match="7 finite numbers"):
        env.step({"mode": "relative", "action": np.zeros(6)})
    with pytest.raises(ValueError, match="mode 3"):
        env.step({"mode": 3, "action": np.zeros(7)})


def test_calvins_oracle_judges_the_task(env):
    closed = env.symbolic_scene_obs(0, np.random.default_rng(0))
    closed[1] = 0.0
    obs, _ = env.reset(seed=0, options={"robot_obs": env.reset(seed=0)[0]["robot_obs"], "scene_obs": closed,
                                        "task": "open_drawer"})
    opened = obs["scene_obs"].copy()
    opened[1] = 0.2
    env.env.scene.reset(opened)  # as if the robot had pulled it
    _, reward, terminated, _, info = env.step({"mode": "relative", "action": np.array([0, 0, 0, 0, 0, 0, 1.0])})
    assert reward == 1.0 and terminated and "open_drawer" in info["completed_tasks"]
    env.start_task("close_drawer")
    _, reward, *_ = env.step({"mode": "relative", "action": np.array([0, 0, 0, 0, 0, 0, 1.0])})
    assert reward == 0.0


def test_segmentation_gives_our_part_ids_from_calvins_own_renders():
    from sim.calvin import CalvinEnv
    from sim.parts import PART_IDS

    e = CalvinEnv("D", segmentation=True)
    try:
        obs, _ = e.reset(seed=0, options={"symbolic": 5})
        for view in ("static", "gripper"):
            seg = obs[f"seg_{view}"]
            assert seg.shape == obs[f"rgb_{view}"].shape[:2] and seg.dtype == np.uint8
        present = set(np.unique(obs["seg_static"]).tolist())
        for part in ("desk", "robot", "drawer_handle", "slider_handle", "button", "switch", "led", "lightbulb"):
            assert PART_IDS[part] in present, part
        assert present & {PART_IDS[f"{c}_block"] for c in ("red", "blue", "pink")}
        import cv2

        for view in ("static", "gripper"):  # the handle bars are their links' grey pixels, the rest drawer / slider
            sat = cv2.cvtColor(obs[f"rgb_{view}"], cv2.COLOR_RGB2HSV)[..., 1]
            seg = obs[f"seg_{view}"]
            for bar, link in (("drawer_handle", "drawer"), ("slider_handle", "slider")):
                assert (sat[seg == PART_IDS[bar]] < 40).all() and (sat[seg == PART_IDS[link]] >= 40).all()
        assert PART_IDS["drawer"] in present and PART_IDS["slider"] in present
        obs, *_ = e.step({"mode": "relative", "action": np.array([0, 0, -1.0, 0, 0, 0, 1])})
        assert PART_IDS["robot"] in np.unique(obs["seg_gripper"]) or PART_IDS["desk"] in np.unique(obs["seg_gripper"])
    finally:
        e.close()


def test_bad_scenes_and_options_are_named():
    from sim.calvin import CalvinEnv, check_scene

    with pytest.raises(ValueError, match="unknown calvin_env scene 'E'; choose one of: A, B, C, D"):
        check_scene("E")
    with pytest.raises(ValueError, match="unknown action mode"):
        CalvinEnv("D", action_mode="joint")


def test_reset_options_are_checked(env):
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"state": 1})
    with pytest.raises(ValueError, match="not both"):
        env.reset(options={"symbolic": 1, "robot_obs": np.zeros(15), "scene_obs": np.zeros(24)})


@pytest.mark.slow
def test_eval_runs_the_search_policy_in_calvins_scene_d(calvin_tiny, tmp_path, monkeypatch):
    import json

    from policy import eval as ev
    from tests.cli_helpers import exit_code

    root = calvin_tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "run"
    argv = ["--env", "calvin", "--segmenter", "hsv:params=segmenters/hsv_params_paper.json", "--search", "ours",
            "--data", str(root), "--tasks", "open_drawer", "--episodes", "1", "--max-steps", "3", "--workers", "1",
            "--routing", "task", "--out", str(out)]
    assert exit_code(ev.main, argv) == 0
    (row,) = [json.loads(x) for x in (out / rf.RESULT_FILE).read_text().splitlines()]
    assert row["steps"] == [3] and json.loads((out / "config.json").read_text())["env"] == "calvin"
    # the privileged oracle reads calvin_env's own segmentation
    assert exit_code(ev.main, [*argv[:2], "--segmenter", "oracle", *argv[4:-1], str(tmp_path / "o")]) == 0
    assert len((tmp_path / "o" / rf.RESULT_FILE).read_text().splitlines()) == 1


def test_every_env_in_a_process_has_its_own_pedestal_and_renders_alike(env):
    """calvin_env puts the robot's pedestal in the process's first client; sim.calvin makes it in each
    env's own client, so a second env renders the same images as the first."""
    import pybullet as p

    from sim.calvin import CalvinEnv

    other = CalvinEnv("D")
    try:
        a, _ = env.reset(seed=0, options={"symbolic": 7})
        b, _ = other.reset(seed=0, options={"symbolic": 7})
        for key in ("rgb_static", "rgb_gripper", "robot_obs", "scene_obs"):
            assert np.array_equal(a[key], b[key]), key
        for e in (env, other):
            cid = e.env.cid
            names = [p.getBodyInfo(p.getBodyUniqueId(i, physicsClientId=cid), physicsClientId=cid)[1]
                     for i in range(p.getNumBodies(physicsClientId=cid))]
            shapes = [p.getVisualShapeData(p.getBodyUniqueId(i, physicsClientId=cid), physicsClientId=cid)[0][2]
                      for i in range(p.getNumBodies(physicsClientId=cid)) if names[i] == b""]
            assert shapes == [p.GEOM_CYLINDER], names  # one pedestal each
    finally:
        other.close()
