"""Robot control, state round trips, start states, lights, physics failures, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from sim import state as S
from sim.start_states import SYMBOLIC_STATES, random_scene_obs, symbolic_scene_obs, symbolic_state
from sim.world import PhysicsBlowUp
from tests.sim_helpers import base_scene_obs, table_pose


def settle(world, steps=15, gripper=1.0):
    for _ in range(steps):
        world.step(np.array([0, 0, 0, 0, 0, 0, gripper]), "relative")


def test_relative_action_moves_tcp_by_the_expected_amount(world_d):
    world_d.set_state(world_d.neutral_robot_obs, base_scene_obs(world_d))
    start = world_d.robot_obs()[:3].copy()
    a = np.array([0.5, -1.0, 0.25, 0, 0, 0, 1.0])
    for _ in range(10):
        world_d.step(a, "relative")
    settle(world_d)
    moved = world_d.robot_obs()[:3] - start
    np.testing.assert_allclose(moved, 10 * 0.02 * a[:3], atol=0.003)


def test_relative_rotation_turns_the_tcp(world_d):
    world_d.set_state(world_d.neutral_robot_obs, base_scene_obs(world_d))
    yaw0 = world_d.robot_obs()[5]
    for _ in range(6):
        world_d.step(np.array([0, 0, 0, 0, 0, 1.0, 1.0]), "relative")
    settle(world_d)
    assert world_d.robot_obs()[5] - yaw0 == pytest.approx(6 * 0.05, abs=0.01)


def test_absolute_action_reaches_the_target(world_d):
    world_d.set_state(world_d.neutral_robot_obs, base_scene_obs(world_d))
    target = np.array([0.1, -0.15, 0.55, np.pi, 0.0, np.pi / 2, 1.0])
    for _ in range(40):
        world_d.step(target, "absolute")
    np.testing.assert_allclose(world_d.robot_obs()[:3], target[:3], atol=0.003)


def test_gripper_encoding_and_last_action_in_robot_obs(world_d):
    world_d.set_state(world_d.neutral_robot_obs, base_scene_obs(world_d))
    settle(world_d, 20, gripper=-1.0)
    obs = world_d.robot_obs()
    assert obs[S.GRIPPER_WIDTH] < 0.005 and obs[S.GRIPPER_ACTION] == -1.0
    settle(world_d, 20, gripper=1.0)
    obs = world_d.robot_obs()
    assert obs[S.GRIPPER_WIDTH] > 0.075 and obs[S.GRIPPER_ACTION] == 1.0


@pytest.mark.slow
def test_grasp_holds_a_1kg_block(world_d):
    obs = base_scene_obs(world_d)
    obs[S.block_slice("blue")] = table_pose(world_d, "blue", 0.15, yaw=np.pi / 2)  # D's blue is small
    world_d.set_state(world_d.neutral_robot_obs, obs)
    block = obs[S.block_slice("blue")][:3]

    def move(target, gripper, steps):
        for _ in range(steps):
            cur = world_d.robot_obs()[:3]
            d = target - cur
            nxt = cur + d * min(1.0, 0.02 / max(np.linalg.norm(d), 1e-9))
            world_d.step(np.concatenate([nxt, [np.pi, 0, np.pi / 2], [gripper]]), "absolute")

    move(block + [0, 0, 0.1], 1.0, 30)
    move(block, 1.0, 25)
    move(block, -1.0, 10)
    move(block + [0, 0, 0.15], -1.0, 40)
    move(block + [0, 0, 0.15], -1.0, 30)  # hold still for a second
    st = world_d.snapshot()
    assert st.scene_obs[S.block_slice("blue")][2] > block[2] + 0.13
    assert st.contacts["blue"] == {"robot"}


def test_reset_to_state_round_trips(world_d, rng):
    for _ in range(5):
        scene_obs = random_scene_obs(world_d.scene, rng)
        robot = world_d.neutral_robot_obs.copy()
        world_d.set_state(robot, scene_obs)
        settle(world_d, 5)
        r1, s1 = world_d.robot_obs(), world_d.scene_obs()
        world_d.set_state(r1, s1)
        np.testing.assert_allclose(world_d.robot_obs(), r1, atol=1e-6)
        np.testing.assert_allclose(world_d.scene_obs(), s1, atol=1e-6)


def test_all_192_symbolic_states_reset_without_interpenetration(world_d, rng):
    assert len(SYMBOLIC_STATES) == 192 and len({s.name for s in SYMBOLIC_STATES}) == 192
    for i, sym in enumerate(SYMBOLIC_STATES):
        world_d.set_state(world_d.neutral_robot_obs, symbolic_scene_obs(world_d.scene, i, rng))
        assert world_d.penetrations() == [], sym.name
        st = world_d.snapshot()
        surfaces = {"table": "table", "slider_left": "slider_shelf", "slider_right": "slider_shelf"}
        for color, place in sym.blocks:
            assert st.contacts[color] == {surfaces[place]}, (sym.name, color, st.contacts[color])
        assert st.scene_obs[S.LED] == sym.led and st.scene_obs[S.LIGHTBULB] == sym.lightbulb


def test_random_resets_put_blocks_on_surfaces_apart(world_d, rng):
    blocks = {"red_block", "blue_block", "pink_block"}
    for _ in range(40):
        world_d.set_state(world_d.neutral_robot_obs, random_scene_obs(world_d.scene, rng))
        assert world_d.penetrations() == []
        st = world_d.snapshot()
        for color, touching in st.contacts.items():
            assert touching & {"table", "slider_shelf", "drawer"}, (color, touching)
            assert not touching & blocks, (color, touching)


def test_led_toggles_on_each_press_and_bulb_follows_switch(world_d):
    obs = base_scene_obs(world_d)
    world_d.set_state(world_d.neutral_robot_obs, obs)
    assert world_d.scene_obs()[S.LED] == 0
    for expected in (1, 0):
        world_d.p.resetJointState(world_d.desk, world_d._j["button"], 0.015)  # pressed...
        world_d.step(np.array([0, 0, 0, 0, 0, 0, 1.0]))
        settle(world_d, 10)  # ...and released by its spring: one press, one toggle
        assert world_d.joint("button") < 0.01
        assert world_d.scene_obs()[S.LED] == expected
    obs[S.SWITCH] = 0.06
    world_d.set_state(world_d.neutral_robot_obs, obs)
    assert world_d.scene_obs()[S.LIGHTBULB] == 1


def test_doors_stay_where_they_are_left(world_d):
    obs = base_scene_obs(world_d)
    obs[S.DRAWER], obs[S.SLIDER] = 0.1, 0.12
    world_d.set_state(world_d.neutral_robot_obs, obs)
    settle(world_d, 30)
    assert world_d.joint("drawer") == pytest.approx(0.1, abs=0.005)
    assert world_d.joint("slider") == pytest.approx(0.12, abs=0.005)


def test_physics_blow_up_is_reported(world_d):
    world_d.set_state(world_d.neutral_robot_obs, base_scene_obs(world_d))
    world_d.p.resetBaseVelocity(world_d.blocks["red"], [400, 0, 300], [0, 0, 0])
    with pytest.raises(PhysicsBlowUp, match="red block"):
        world_d.step(np.array([0, 0, 0, 0, 0, 0, 1.0]))


@pytest.mark.parametrize("robot_len, scene_len, message", [
    (14, 24, r"robot_obs must have shape \(15,\), got shape \(14,\)"),
    (15, 23, r"scene_obs must have shape \(24,\), got shape \(23,\)"),
])
def test_wrong_length_state_is_a_clear_error(world_d, robot_len, scene_len, message):
    with pytest.raises(ValueError, match=message):
        world_d.set_state(np.zeros(robot_len), np.zeros(scene_len))


@pytest.mark.parametrize("action, mode, message", [
    (np.zeros(6), "relative", r"action must have shape \(7,\).*got shape \(6,\)"),
    (np.array([0, 0, 1.5, 0, 0, 0, 1]), "relative",
     r"relative action out of range at \(index, value\) \[\(2, 1.5\)\]; valid: -1 to 1"),
    (np.array([0, 0, 0, 0, 0, 0, 2]), "relative", r"gripper action 2.0 out of range"),
    (np.array([3.0, 0, 0.5, 0, 0, 0, 1]), "absolute", r"absolute TCP x=3.000 outside the workspace"),
    (np.array([np.nan, 0, 0, 0, 0, 0, 1]), "relative", r"non-finite"),
    (np.zeros(7), "joint", r"unknown action mode 'joint'; choose one of: absolute, relative"),
])
def test_bad_action_is_a_clear_error(world_d, action, mode, message):
    with pytest.raises(ValueError, match=message):
        world_d.step(action, mode)


@pytest.mark.parametrize("key", [192, -1, "led2-nothing"])
def test_unknown_symbolic_state_is_a_clear_error(key):
    with pytest.raises(ValueError, match=r"unknown symbolic state .*valid: an index 0..191 or a name"):
        symbolic_state(key)
