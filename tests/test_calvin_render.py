"""sim.calvin_render: calvin_env's cameras with the robot's unseen links hidden, equal bit for bit.

The replay test needs calvin_env (not on PyPI: pip install -e ../shared/third_party/calvin_env and
its requirements); without it, it is skipped, saying why. The geometry tests need nothing."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from sim.calvin import calvin_missing
from sim.calvin_render import clip_matrix, mesh_box, unseen

needs_calvin = pytest.mark.skipif(calvin_missing() is not None, reason=f"calvin_env unavailable: {calvin_missing()}")


def _look(eye, target, up=(0.0, 0.0, 1.0)):
    """An OpenGL view matrix (column-major, as PyBullet's) and a 60 degree projection."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    f = (target - eye) / np.linalg.norm(target - eye)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = s, u, -f
    view[:3, 3] = -view[:3, :3] @ eye
    n, fa, t = 0.01, 2.0, 1 / np.tan(np.radians(30))
    proj = np.array([[t, 0, 0, 0], [0, t, 0, 0], [0, 0, -(fa + n) / (fa - n), -2 * fa * n / (fa - n)], [0, 0, -1, 0]])
    return view.T.ravel().tolist(), proj.T.ravel().tolist()


def _cube(centre, half=0.05):
    c = np.asarray(centre, float)
    return np.array([c + half * np.array([x, y, z]) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])


def test_a_box_is_unseen_only_behind_the_eye_or_beyond_a_side():
    clip = clip_matrix(*_look((0, 0, 0), (1, 0, 0)))  # the camera looks along +x
    assert not unseen(clip, _cube((1.0, 0, 0)))  # straight ahead
    assert unseen(clip, _cube((-1.0, 0, 0)))  # behind the eye
    assert unseen(clip, _cube((1.0, 3.0, 0)))  # far beyond the left edge
    assert unseen(clip, _cube((1.0, 0, -3.0)))  # below the bottom edge
    assert not unseen(clip, _cube((0.0, 0, 0), half=0.2))  # straddles the eye plane: kept
    assert not unseen(clip, _cube((1.0, 0.6, 0)))  # overlaps the left edge: kept


def test_mesh_boxes_are_read_from_obj_and_both_stl_forms(tmp_path):
    obj = tmp_path / "m.obj"
    obj.write_text("# a mesh\nv 0 0 0\nv 1 2 3\nvn 0 0 1\nv -1 0.5 0\nf 1 2 3\n")
    box = mesh_box(str(obj), (2.0, 1.0, 1.0))
    assert box.shape == (8, 3)
    assert np.allclose(box.min(0), [-2, 0, 0]) and np.allclose(box.max(0), [2, 2, 3])
    tri = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 4.0, -1.0)]
    ascii_stl = tmp_path / "a.stl"
    vertices = "".join(f"   vertex {x} {y} {z}\n" for x, y, z in tri)
    ascii_stl.write_text(f"solid t\n facet normal 0 0 1\n  outer loop\n{vertices}  endloop\n endfacet\nendsolid t\n")
    binary_stl = tmp_path / "b.STL"
    binary_stl.write_bytes(b"\0" * 80 + struct.pack("<I", 1) + struct.pack("<12fH", 0, 0, 1, *sum(tri, ()), 0))
    for path in (ascii_stl, binary_stl):
        box = mesh_box(str(path), (1.0, 1.0, 1.0))
        assert np.allclose(box.min(0), [0, 0, -1]) and np.allclose(box.max(0), [1, 4, 0]), path
    assert mesh_box(str(tmp_path / "missing.obj"), (1, 1, 1)) is None
    assert mesh_box(str(tmp_path / "m.dae"), (1, 1, 1)) is None


@needs_calvin
@pytest.mark.slow
def test_renders_equal_calvin_envs_own_bit_for_bit_on_a_replayed_demonstration():
    """A scripted demonstration (open the drawer, then more) replayed in two calvin_env clients, one
    rendering as calvin_env does and one through FastRender: every frame's rgb, depth and segmentation
    (with link indices) of both cameras are equal, and links were hidden in the gripper camera."""
    from sim.calvin import CalvinEnv
    from sim.dataset import frame_arrays
    from sim.demos.calvin_world import CalvinWorld
    from sim.demos.play import record_session
    from sim.tasks import TASKS

    world = CalvinWorld("D")
    plain = CalvinEnv("D", depth=True, segmentation=True, fast_render=False)
    fast = CalvinEnv("D", depth=True, segmentation=True)
    try:
        assert plain.fast_render is None and fast.fast_render is not None
        rec = record_session(world, np.random.default_rng([0, TASKS.index("open_drawer"), ord("D")]), "open_drawer",
                             extra_tasks=1, render=False)
        first = rec.frames[0]
        for env in (plain, fast):
            env.reset(seed=0, options={"robot_obs": first.robot_obs, "scene_obs": first.scene_obs})
        masks = plain._calls.masks
        for i in range(0, len(rec.frames)):
            action = {"mode": "absolute", "action": frame_arrays(rec.frames, i)["actions"]}
            a, b = plain.step(action)[0], fast.step(action)[0]
            for key in a:
                assert np.array_equal(a[key], b[key]), (i, key)
            for size in ((200, 200), (84, 84)):
                assert np.array_equal(masks[(plain.env.cid, *size)], masks[(fast.env.cid, *size)]), (i, size)
        assert fast.fast_render.stats["hidden_links"] > 2 * len(rec.frames)
    finally:
        for env in (plain, fast):
            env.close()
        world.close()


@needs_calvin
def test_the_calvin_step_benchmark_compares_both_renders_frame_by_frame(tmp_path):
    import json

    from policy.tools.bench_calvin import PARTS, main

    out = tmp_path / "calvin_step.json"
    perf = tmp_path / "performance.md"
    assert main(["--steps", "10", "--json", str(out), "--performance", str(perf), "--note", "a test"]) == 0
    res = json.loads(out.read_text())
    assert res["steps"] == 10 and res["equal_frames"] == 10 and res["hidden_links_per_step"] > 0
    for mode in ("calvin_env", "calvin_render"):
        ms = res["modes"][mode]["ms_per_step"]
        assert set(ms) == set(PARTS) and all(v >= 0 for v in ms.values())
    text = perf.read_text()
    assert "10 of 10" in text and "Goal: at least 30 control steps per second" in text and "; a test" in text
    with pytest.raises(SystemExit):
        main(["--scene", "E"])


def test_fast_render_equals_a_plain_render_in_any_pybullet_scene():
    """FastRender needs only PyBullet: the stock Panda with a camera on its hand, random arm poses;
    every render with the unseen links hidden equals the plain render (rgb, depth, segmentation)
    and the links' colours come back."""
    import pybullet as p
    import pybullet_data

    from sim.calvin_render import FastRender

    cid = p.connect(p.DIRECT)
    try:
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        p.loadURDF("plane.urdf", physicsClientId=cid)
        robot = p.loadURDF("franka_panda/panda.urdf", useFixedBase=True, physicsClientId=cid)
        p.loadURDF("cube_small.urdf", [0.5, 0.0, 0.05], physicsClientId=cid)
        fast = FastRender(p, cid, robot)
        assert fast.boxes  # the arm's meshes were read
        before = p.getVisualShapeData(robot, physicsClientId=cid)
        proj = p.computeProjectionMatrixFOV(75, 1.0, 0.01, 2.0)
        rng = np.random.default_rng(0)
        hidden = 0
        for _ in range(8):
            for j in range(7):
                p.resetJointState(robot, j, rng.uniform(-1.5, 1.5), physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
            pos, orn = p.getLinkState(robot, 11, physicsClientId=cid)[4:6]
            rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
            view = p.computeViewMatrix(pos, (np.asarray(pos) + rot[:, 2]).tolist(), (-rot[:, 0]).tolist())
            for size, v in ((84, view), (120, p.computeViewMatrix([1.5, -1.0, 1.2], [0.3, 0, 0.3], [0, 0, 1]))):
                kw = dict(width=size, height=size, viewMatrix=v, projectionMatrix=proj,
                          flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX)
                hidden += len(fast.unseen_links(v, proj))
                a = p.getCameraImage(**kw, physicsClientId=cid)
                b = fast(**kw)
                for k in (2, 3, 4):
                    assert np.array_equal(np.asarray(a[k]), np.asarray(b[k])), k
        assert hidden > 0 and fast.stats["hidden_links"] == hidden
        assert p.getVisualShapeData(robot, physicsClientId=cid) == before
        # light or shadow settings: rendered as asked, nothing hidden
        fast(width=32, height=32, viewMatrix=view, projectionMatrix=proj, shadow=1)
        assert fast.stats["renders"] == 16
    finally:
        p.disconnect(cid)
