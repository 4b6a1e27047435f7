"""Scripted experts in calvin_env's own scenes (sim.demos.calvin_world, sim.demos.calvin_experts).

They need calvin_env (not on PyPI: pip install -e ../shared/third_party/calvin_env and its
requirements); without it they are skipped, saying why."""

from __future__ import annotations

import numpy as np
import pytest

from sim.calvin import calvin_missing

pytestmark = pytest.mark.skipif(calvin_missing() is not None, reason=f"calvin_env unavailable: {calvin_missing()}")


@pytest.fixture(scope="module")
def world_d():
    from sim.demos.calvin_world import CalvinWorld

    w = CalvinWorld("D")
    yield w
    w.close()


def test_geometry_is_probed_in_the_loaded_meshes_and_follows_the_scene(world_d):
    from sim.demos.calvin_world import CalvinWorld

    g = world_d.geometry
    # the drawer's bar sticks out in front of the drawer with a gap behind it a finger fits in
    assert g.bar.hi[1] + 0.03 < g.drawer_front_y and g.bar.lo[2] < g.bar.hi[2]
    # the knob is on the door, the button stands on the table, the shelf and the table top are level
    lo, hi = g.door_span(0.0)
    assert lo < g.knob.centre[0] < hi and g.knob.lo[1] < g.door.lo[1] + 0.05
    assert g.table_z < g.button_top < g.table_z + 0.06
    assert abs(g.shelf_z - g.table_z) < 0.01 and g.drawer_floor_z < g.table_z - 0.05
    # joints move their features along their world axes: the drawer toward the robot, the door left
    assert g.drawer_bar(0.2).lo[1] == pytest.approx(g.bar.lo[1] - 0.2, abs=1e-6)
    assert g.door_knob(0.1).lo[0] == pytest.approx(g.knob.lo[0] - 0.1, abs=1e-6)
    other = CalvinWorld("B")
    try:  # scene B has its button and switch on the other side: read, not copied
        assert np.sign(other.geometry.button.centre[0]) != np.sign(g.button.centre[0])
        assert np.sign(other.geometry.switch.centre[0]) != np.sign(g.switch.centre[0])
    finally:
        other.close()


def test_the_hand_proxy_sees_the_table_and_the_blocks(world_d):
    g = world_d.geometry
    x, y = g.surfaces["table"].centre[:2]
    assert world_d.hand_clear([x, y, 0.7], np.pi / 2)
    assert not world_d.hand_clear([x, y, g.table_z - 0.01], np.pi / 2)  # fingers in the table top
    obs = world_d.scene_obs()
    obs[6:12] = [x, y, g.table_z + 0.021, 0, 0, 0]
    world_d.set_state(None, obs)
    assert not world_d.hand_clear([x, y, g.table_z + 0.03], np.pi / 2, open_=False)  # closed fingers in the block
    assert world_d.hand_clear([x, y, g.table_z + 0.03], np.pi / 2)  # open, they straddle it
    assert world_d.hand_clear([x, y, 0.7], np.pi / 2, ignore=("red",))


def test_random_scenes_are_seeded_apart_and_square_on_the_shelf(world_d):
    from sim import state as S
    from sim.calvin import COLORS

    a = world_d.random_scene_obs(np.random.default_rng(3), {"slider_left": 1, "slider_right": 1})
    assert np.array_equal(a, world_d.random_scene_obs(np.random.default_rng(3), {"slider_left": 1, "slider_right": 1}))
    for c in COLORS:
        yaw = a[S.block_slice(c)][5]
        assert min(abs((yaw - k * np.pi / 2 + np.pi) % (2 * np.pi) - np.pi) for k in range(4)) <= 0.1 + 1e-9
    xy = [a[S.block_slice(c)][:2] for c in COLORS]
    assert all(np.hypot(*(p - q)) > 0.05 for i, p in enumerate(xy) for q in xy[i + 1:])
    with pytest.raises(ValueError, match="unknown surface"):
        world_d.random_scene_obs(np.random.default_rng(0), {"floor": 1.0})


@pytest.mark.parametrize("task", ["open_drawer", "move_slider_left", "turn_on_led", "lift_red_block_table",
                                  "turn_off_lightbulb", "place_in_drawer"])
def test_experts_do_tasks_that_calvins_own_oracle_accepts(world_d, task):
    from sim.demos.play import record_session
    from sim.tasks import TASKS

    rng = np.random.default_rng([0, TASKS.index(task), ord("D")])
    rec = record_session(world_d, rng, task, extra_tasks=0, render=False)
    done = [a for a in rec.attempts if a[0] == task]
    assert done and done[0][1], rec.attempts
    w = [x for x in rec.windows if x.task == task][0]
    # the window's recorded absolute actions, replayed from its first frame: CALVIN's oracle accepts again
    from sim.dataset import frame_arrays

    first = rec.frames[w.start]
    world_d.set_state(first.robot_obs, first.scene_obs)
    start = world_d.snapshot()
    for i in range(w.start, w.end):
        world_d.step(frame_arrays(rec.frames, i)["actions"], "absolute")
    assert world_d.judge(task, start, world_d.snapshot())


def test_recorded_frames_carry_calvins_cameras(world_d):
    from sim.demos.play import record_session
    from sim.tasks import TASKS

    rng = np.random.default_rng([1, TASKS.index("turn_on_led"), ord("D")])
    rec = record_session(world_d, rng, "turn_on_led", extra_tasks=0, render=True)
    assert rec.windows
    f = rec.frames[0]
    assert f.rgb_static.shape == (200, 200, 3) and f.rgb_gripper.shape == (84, 84, 3)
    assert not np.array_equal(rec.frames[0].rgb_gripper, rec.frames[len(rec.frames) // 2].rgb_gripper)


def test_block_poses_come_in_our_order_in_every_scene():
    """calvin_env's scene A lists its blocks pink, blue, red: our scene_obs is red, blue, pink there too."""
    from sim import state as S
    from sim.calvin import CalvinEnv
    from sim.demos.calvin_world import CalvinWorld

    w = CalvinWorld("A")
    env = CalvinEnv("A")
    try:
        assert [o.name for o in w.e.scene.movable_objects][0] == "block_pink"
        for color in ("red", "blue", "pink"):
            pos = w.p.getBasePositionAndOrientation(w.block_uid(color), physicsClientId=w.cid)[0]
            assert np.allclose(w.scene_obs()[S.block_slice(color)][:3], pos)
        obs = w.scene_obs()
        obs[S.block_slice("red")][:2] = [0.1, -0.1]
        w.set_state(None, obs)
        assert np.allclose(w.p.getBasePositionAndOrientation(w.block_uid("red"), physicsClientId=w.cid)[0][:2],
                           [0.1, -0.1], atol=1e-3)
        o, _ = env.reset(seed=0, options={"symbolic": 0})  # red and blue on the table, pink in the left compartment
        box = env.scene_cfg.surfaces["slider_left"]
        assert box[0][0] <= o["scene_obs"][S.block_slice("pink")][0] <= box[1][0]
    finally:
        w.close()
        env.close()


def test_the_geometry_picture_projects_features_onto_their_pixels():
    from sim.demos.calvin_world import CalvinWorld
    from sim.demos.expert_report import project
    from sim.parts import PART_IDS

    w = CalvinWorld("D", segmentation=True)
    try:
        w.set_state(None, w.geometry._probe_obs(None))
        seg = w.render_static(segmentation=True)["seg"]
        top = [*w.geometry.button.centre[:2], w.geometry.button_top]
        x, y = project(w.e.cameras[0], [top])[0].astype(int)
        assert seg[y, x] == PART_IDS["button"]
    finally:
        w.close()
