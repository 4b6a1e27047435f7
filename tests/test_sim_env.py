"""The Gymnasium environment: registration, the env checker, resets, determinism, info, errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim  # noqa: F401  (registers the ids)
from sim.start_states import SYMBOLIC_STATES


@pytest.fixture(scope="module")
def env():
    e = gym.make("CalvinLike-D-v0")
    yield e
    e.close()


def test_ids_are_registered_per_scene():
    for name in ("A", "B", "C", "D"):
        assert f"CalvinLike-{name}-v0" in gym.envs.registry
    assert gym.envs.registry["CalvinLike-D-v0"].max_episode_steps == 360


@pytest.mark.parametrize("mode", ["relative", "absolute"])
def test_passes_gymnasium_env_checker(mode):
    e = gym.make("CalvinLike-A-v0", action_mode=mode, depth=True, segmentation=True)
    try:
        check_env(e.unwrapped, skip_render_check=True)
        obs, _ = e.reset(seed=0)
        assert set(obs) == {"rgb_static", "rgb_gripper", "robot_obs", "scene_obs", "depth_static",
                            "depth_gripper", "seg_static", "seg_gripper"}
    finally:
        e.close()


def _rollout(e, seed, steps=12):
    obs, _ = e.reset(seed=seed)
    out = [obs]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, *_ = e.step(rng.uniform(-1, 1, 7))
        out.append(obs)
    return out


def test_seeded_reset_and_rollout_are_deterministic(env):
    other = gym.make("CalvinLike-D-v0")
    try:
        a, b, c = _rollout(env, 7), _rollout(other, 7), _rollout(env, 7)
        for x, y, z in zip(a, b, c):
            for k in x:
                assert np.array_equal(x[k], y[k]) and np.array_equal(x[k], z[k]), k
        d = _rollout(env, 8, steps=0)
        assert not np.array_equal(a[0]["scene_obs"], d[0]["scene_obs"])
    finally:
        other.close()


def test_reset_after_steps_starts_a_new_physics_client(env):
    # a used PyBullet client does not step exactly like a new one (DeskWorld.renew; the data-set test
    # test_a_recording_does_not_depend_on_what_the_worker_ran_before shows the drift), so an episode
    # must not depend on the episodes before it in the same env
    world = env.unwrapped.world
    env.reset(seed=1)
    client = world.p
    env.reset(seed=2)  # nothing stepped: the client is kept
    assert world.p is client
    env.step(env.action_space.sample())
    env.reset(seed=1)
    assert world.p is not client and world.p.isConnected() and not client.isConnected()
    obs, *_ = env.step(np.zeros(7))
    assert obs["rgb_static"].shape == (200, 200, 3)


def test_reset_to_stored_state(env):
    obs, _ = env.reset(seed=1)
    stored = (obs["robot_obs"].copy(), obs["scene_obs"].copy())
    env.reset(seed=2)
    again, _ = env.reset(options={"robot_obs": stored[0], "scene_obs": stored[1]})
    np.testing.assert_allclose(again["robot_obs"], stored[0], atol=1e-6)
    np.testing.assert_allclose(again["scene_obs"], stored[1], atol=1e-6)


def test_symbolic_reset_and_task_reward(env):
    closed = next(s.name for s in SYMBOLIC_STATES if s.drawer == "closed")
    obs, info = env.reset(seed=0, options={"symbolic": closed, "task": "open_drawer"})
    assert info["task"] == "open_drawer" and info["completed_tasks"] == []
    assert obs["scene_obs"][1] == 0.0
    w = env.unwrapped.world
    w.p.resetJointState(w.desk, w._j["drawer"], 0.2)
    obs, reward, terminated, truncated, info = env.step(np.array([0, 0, 0, 0, 0, 0, 1.0]))
    assert reward == 1.0 and terminated and not truncated
    assert "open_drawer" in info["completed_tasks"]
    assert info["state"].scene_obs[1] > 0.12


def test_physics_blow_up_ends_the_episode_with_a_reason(env):
    env.reset(seed=0, options={"symbolic": 3})
    w = env.unwrapped.world
    w.p.resetBaseVelocity(w.blocks["blue"], [500, 0, 0], [0, 0, 0])
    obs, reward, terminated, truncated, info = env.step(np.zeros(7))
    assert terminated and reward == 0.0
    assert info["failure"].startswith("physics blow-up: blue block")
    assert obs["rgb_static"].shape == (200, 200, 3)


@pytest.mark.parametrize("options, message", [
    ({"symbolic": 500}, r"unknown symbolic state 500"),
    ({"colour": "red"}, r"unknown reset option\(s\) \['colour'\]; valid: robot_obs, scene_obs, symbolic, task"),
    ({"scene_obs": np.zeros(24)}, r"needs both robot_obs and scene_obs"),
    ({"robot_obs": np.zeros(15), "scene_obs": np.zeros(20)}, r"scene_obs must have shape \(24,\)"),
    ({"task": "fly"}, r"unknown task 'fly'; choose one of: rotate_red_block_right"),
])
def test_bad_reset_options_are_clear_errors(env, options, message):
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0, options=options)


def test_unknown_scene_and_mode_are_clear_errors():
    with pytest.raises(ValueError, match="unknown scene 'F'; choose one of: A, B, C, D"):
        gym.make("CalvinLike-v0", scene="F")
    with pytest.raises(ValueError, match="unknown action mode 'joints'; choose one of: absolute, relative"):
        gym.make("CalvinLike-v0", scene="A", action_mode="joints")


def test_mixed_mode_steps_each_action_in_its_own_mode():
    mixed, rel = (gym.make("CalvinLike-D-v0", action_mode=m) for m in ("mixed", "relative"))
    try:
        for e in (mixed, rel):
            e.reset(seed=3)
        step_rel = np.array([0.5, -0.3, 0.2, 0.0, 0.0, 0.1, 1.0])
        o_mixed, *_ = mixed.step({"mode": 1, "action": step_rel})
        o_rel, *_ = rel.step(step_rel)
        assert np.array_equal(o_mixed["robot_obs"], o_rel["robot_obs"])
        target = np.concatenate([o_rel["robot_obs"][:3] + [0.02, 0.0, -0.01], o_rel["robot_obs"][3:6], [-1.0]])
        o_mixed, *_ = mixed.step({"mode": "absolute", "action": target})
        assert o_mixed["robot_obs"][14] == -1.0  # the absolute step's gripper command took effect
        assert o_mixed["robot_obs"][0] > o_rel["robot_obs"][0]  # and it moved towards the absolute target
        with pytest.raises(ValueError, match="mode"):
            mixed.step({"mode": 2, "action": step_rel})
        with pytest.raises(ValueError, match="mixed-mode action is a dict"):
            mixed.step(step_rel)
    finally:
        for e in (mixed, rel):
            e.close()


def test_start_task_judges_from_the_current_state(env):
    env.reset(options={"symbolic": 0, "task": "open_drawer"})
    inner = env.unwrapped
    inner.world.set_state(inner.world.robot_obs(), _with_drawer(inner.world.scene_obs(), 0.2))
    info = inner.start_task("close_drawer")
    assert info["task"] == "close_drawer" and info["completed_tasks"] == []
    obs, reward, terminated, *_ = env.step(np.zeros(7))
    assert reward == 0.0 and not terminated  # nothing moved since the subtask began
    with pytest.raises(ValueError, match="unknown task"):
        inner.start_task("fly")


def _with_drawer(scene_obs, q):
    from sim import state as S

    s = np.array(scene_obs, dtype=float)
    s[S.DRAWER] = q
    return s
