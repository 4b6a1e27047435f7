"""Each of the 34 success conditions: one state pair where it holds, one where it does not.

States are built by setting joints and block poses directly in a scene-D world; contacts come
from the simulator, as in a rollout.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim import oracle
from sim import state as S
from sim.tasks import TASKS
from tests.sim_helpers import base_scene_obs, drawer_pose, held, slider_pose, snapshot, table_pose

COLORS = ("red", "blue", "pink")


def _with(obs, **changes):
    out = obs.copy()
    for key, value in changes.items():
        if key in COLORS:
            out[S.block_slice(key)] = value
        else:
            out[getattr(S, key.upper())] = value
    return out


def _on_table(world, base):
    """Base layout with every block on the table, apart."""
    return _with(base, red=table_pose(world, "red", 0.0), blue=table_pose(world, "blue", 0.12),
                 pink=table_pose(world, "pink", 0.25))


def cases(world, task):
    """(start, end_success, end_failure) WorldStates for ``task``."""
    base = _on_table(world, base_scene_obs(world))
    s = lambda obs, robot=None: snapshot(world, obs, robot)  # noqa: E731
    parts = task.split("_")
    if task.startswith("rotate_"):
        c, d = parts[1], parts[3]
        sign = 1 if d == "left" else -1
        start = s(base)
        pose = base[S.block_slice(c)].copy()
        ok, bad = pose.copy(), pose.copy()
        ok[5] += sign * np.deg2rad(90)
        bad[5] += sign * np.deg2rad(30)
        return start, s(_with(base, **{c: ok})), s(_with(base, **{c: bad}))
    if task.startswith("push_") and task != "push_into_drawer":
        c, d = parts[1], parts[3]
        sign = 1 if d == "right" else -1
        # the pushed block alone on the table, the other two in the shelf compartments
        left, right = [o for o in COLORS if o != c]
        start_obs = _with(base, **{c: table_pose(world, c, 0.15), left: slider_pose(world, left, "left"),
                                   right: slider_pose(world, right, "right")})
        ok = _with(start_obs, **{c: table_pose(world, c, 0.15 + sign * 0.13)})
        bad = _with(start_obs, **{c: table_pose(world, c, 0.15 + sign * 0.05)})
        return s(start_obs), s(ok), s(bad)
    if task in ("move_slider_left", "move_slider_right"):
        a, b, c = (0.0, 0.2, 0.1) if task.endswith("left") else (0.25, 0.05, 0.15)
        return s(_with(base, slider=a)), s(_with(base, slider=b)), s(_with(base, slider=c))
    if task in ("open_drawer", "close_drawer"):
        a, b, c = (0.0, 0.15, 0.1) if task == "open_drawer" else (0.2, 0.0, 0.1)
        return s(_with(base, drawer=a)), s(_with(base, drawer=b)), s(_with(base, drawer=c))
    if task.startswith("lift_"):
        c, where = parts[1], parts[3]
        if where == "table":
            start_obs = base
        elif where == "slider":
            start_obs = _with(base, **{c: slider_pose(world, c, "right")})
        else:
            start_obs = _with(base, drawer=0.22, **{c: drawer_pose(world, c, 0.22)})
        p0 = start_obs[S.block_slice(c)][:3]
        rise = 0.08
        robot_ok, ok = held(world, start_obs, c, p0 + [0, 0, rise])
        start = s(start_obs)
        end_ok = s(ok, robot_ok)
        robot_bad, bad = held(world, start_obs, c, p0 + [0, 0, 0.02])  # held but barely raised
        return start, end_ok, s(bad, robot_bad)
    if task in ("place_in_slider", "place_in_drawer"):
        c = "red"
        base2 = _with(base, drawer=0.22, pink=slider_pose(world, "pink", "right"))
        robot_start, start_obs = held(world, base2, c, np.array([0.0, -0.2, 0.6]))
        target = slider_pose(world, c, "left") if task == "place_in_slider" else drawer_pose(world, c, 0.22)
        ok = _with(start_obs, **{c: target})
        bad = _with(start_obs, **{c: table_pose(world, c, 0.0)})
        return s(start_obs, robot_start), s(ok), s(bad)
    if task == "push_into_drawer":
        start_obs = _with(base, drawer=0.22)
        ok = _with(start_obs, red=drawer_pose(world, "red", 0.22))
        bad = _with(start_obs, red=table_pose(world, "red", -0.03, -0.15))
        return s(start_obs), s(ok), s(bad)
    if task == "stack_block":
        top = table_pose(world, "blue", 0.12)
        top[2] += world.scene.block_extent("red")[2] / 2 + world.scene.block_extent("blue")[2] / 2
        ok = _with(base, red=top)
        return s(base), s(ok), s(base)
    if task == "unstack_block":
        top = table_pose(world, "blue", 0.12)
        top[2] += world.scene.block_extent("red")[2] / 2 + world.scene.block_extent("blue")[2] / 2
        stacked = _with(base, red=top)
        return s(stacked), s(base), s(stacked)
    lights = {"turn_on_lightbulb": ("switch", 0.0, 0.088), "turn_off_lightbulb": ("switch", 0.088, 0.0),
              "turn_on_led": ("led", 0.0, 1.0), "turn_off_led": ("led", 1.0, 0.0)}
    key, a, b = lights[task]
    return s(_with(base, **{key: a})), s(_with(base, **{key: b})), s(_with(base, **{key: a}))


@pytest.mark.parametrize("task", TASKS)
def test_condition_holds_and_fails(world_d, task):
    start, ok, bad = cases(world_d, task)
    assert oracle.is_success(task, start, ok), (task, start.contacts, ok.contacts)
    assert not oracle.is_success(task, start, bad), (task, start.contacts, bad.contacts)


def test_held_block_touches_only_robot(world_d):
    base = base_scene_obs(world_d)
    robot, obs = held(world_d, base, "red", np.array([0.05, -0.12, 0.55]))
    st = snapshot(world_d, obs, robot)
    assert st.contacts["red"] == {"robot"}


def test_completed_tasks_lists_every_completed_task(world_d):
    base = base_scene_obs(world_d)
    start = snapshot(world_d, base)
    end_obs = base.copy()
    end_obs[S.SLIDER] = 0.25
    end_obs[S.DRAWER] = 0.2
    end_obs[S.LED] = 1.0
    end = snapshot(world_d, end_obs)
    assert oracle.completed_tasks(start, end) == ["move_slider_left", "open_drawer", "turn_on_led"]
    assert oracle.completed_tasks(start, start) == []


def test_unknown_task_is_a_clear_error(world_d):
    st = snapshot(world_d, base_scene_obs(world_d))
    with pytest.raises(ValueError, match="unknown task 'open_the_drawer'.*open_drawer"):
        oracle.is_success("open_the_drawer", st, st)


def test_relative_rotation_matches_scipy():
    from scipy.spatial.transform import Rotation as R

    rng = np.random.default_rng(0)
    for _ in range(200):
        a, b = rng.uniform(-np.pi, np.pi, 3) * [0.3, 0.3, 1], rng.uniform(-np.pi, np.pi, 3) * [0.3, 0.3, 1]
        ref = (R.from_euler("xyz", b) * R.from_euler("xyz", a).inv()).as_euler("xyz", degrees=True)
        np.testing.assert_allclose(oracle._relative_rotation_deg(a, b), ref, atol=1e-6)
