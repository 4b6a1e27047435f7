"""Demonstrations: the generator, the CALVIN-layout writer and reader, resuming, replay, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.demos import collect
from sim.dataset import CalvinSplit, CorruptFrame, SplitWriter, frame_path, open_dataset
from sim.demos.play import Frame, Recording, Window
from sim.tasks import TASKS


def _settings(**over) -> collect.Settings:
    p = dict(collect.PRESETS["tiny"])
    p.update(over)
    return collect.Settings(seed=0, instructions="test", **p)


def test_tiny_data_set_has_calvin_layout(tiny):
    out, summary = tiny
    assert summary["new_recordings"] == 4
    for split in ("training", "validation"):
        d = out / split
        ids = np.load(d / "ep_start_end_ids.npy")
        assert ids.ndim == 2 and ids.shape[1] == 2 and (ids[:, 1] >= ids[:, 0]).all()
        ann = np.load(d / "lang_annotations" / "auto_lang_ann.npy", allow_pickle=True).item()
        n = len(ann["language"]["task"])
        assert n >= 2 and len(ann["language"]["ann"]) == n and len(ann["info"]["indx"]) == n
        assert ann["language"]["emb"].shape == (n, 1, 384) and ann["language"]["emb"].dtype == np.float32
        assert all(isinstance(a, str) and a for a in ann["language"]["ann"])
        for s, e in ann["info"]["indx"]:
            assert any(lo <= s <= e <= hi for lo, hi in ids)
        scene_info = np.load(d / "scene_info.npy", allow_pickle=True).item()
        assert list(scene_info) == (["A"] if split == "training" else ["D"])
        z = np.load(frame_path(d, int(ids[0, 0])))
        shapes = {k: z[k].shape for k in z.files}
        assert shapes == {"actions": (7,), "rel_actions": (7,), "robot_obs": (15,), "scene_obs": (24,),
                          "rgb_static": (200, 200, 3), "rgb_gripper": (84, 84, 3)}
        assert z["rgb_static"].dtype == np.uint8


def test_no_scene_d_frame_in_training(tiny):
    out, _ = tiny
    train = CalvinSplit(out / "training")
    assert "D" not in train.scene_info and {w.scene for w in train.windows} == {"A"}
    manifest = json.loads((out / "training" / "manifest.json").read_text())
    assert {r["scene"] for r in manifest["recordings"]} == {"A"}


def test_instructions_come_from_the_train_set(tiny, instructions):
    out, _ = tiny
    for split in open_dataset(out).values():
        for w in split.windows:
            assert w.instruction in instructions[w.task]


def test_reader_gives_windows_by_task_and_scene_and_frames_lazily(tiny):
    out, _ = tiny
    val = open_dataset(out)["validation"]
    (w,) = val.windows_for(task="open_drawer", scene="D")
    frames = list(val.window_frames(w, keys=("scene_obs",), stride=4))
    assert len(frames) == len(range(w.start, w.end + 1, 4))
    assert frames[-1]["scene_obs"][1] > frames[0]["scene_obs"][1]  # the drawer opened
    assert val.tasks() == ["open_drawer", "turn_on_led"]


def test_actions_follow_calvin_definitions(tiny):
    out, _ = tiny
    split = CalvinSplit(out / "training")
    w = split.windows[0]
    a, b = split.frame(w.start + 5), split.frame(w.start + 6)
    np.testing.assert_allclose(a["actions"][:6], b["robot_obs"][:6])
    expected = np.clip(b["robot_obs"][:3] - a["robot_obs"][:3], -0.02, 0.02) / 0.02
    np.testing.assert_allclose(a["rel_actions"][:3], expected)
    assert a["actions"][6] == a["rel_actions"][6] and a["actions"][6] in (-1.0, 1.0)


def test_recorded_windows_replay_as_successes(tiny):
    from sim.demos.replay import replay_window
    from sim.world import DeskWorld

    out, _ = tiny
    worlds = {}
    for split in open_dataset(out).values():
        for w in split.windows:
            world = worlds.setdefault(w.scene, DeskWorld(w.scene))
            assert replay_window(world, split, w, "relative")[0], (w.task, w.scene)
    for world in worlds.values():
        world.close()


def test_rerun_resumes_without_duplicates_and_cleans_a_killed_commit(tiny, instructions):
    out, _ = tiny
    train = out / "training"
    before = json.loads((train / "manifest.json").read_text())
    # what a kill in the middle of a commit leaves: a staged recording and a frame past the end
    (train / ".staging" / "A-x-0").mkdir(parents=True)
    stray = frame_path(train, before["next_frame"])
    stray.write_bytes(b"half")
    summary = collect.collect(out, _settings(), workers=1, instructions=instructions, embed=False)
    assert summary["new_recordings"] == 0
    assert not stray.exists() and not (train / ".staging").exists()
    assert json.loads((train / "manifest.json").read_text()) == before


def test_generation_is_deterministic_and_resumable(tmp_path, instructions):
    settings = _settings(tasks=("turn_on_led",), val_per_task=0, per_task=2)
    full = tmp_path / "full"
    collect.collect(full, settings, workers=1, instructions=instructions, embed=False)
    part = tmp_path / "part"
    one = _settings(tasks=("turn_on_led",), val_per_task=0, per_task=2)
    # a run killed after its first recording: simulate by committing only the first unit
    units = collect.units(one)
    writer = SplitWriter(part / "training", one.as_dict())
    result = collect.run_unit((one, units[0], str(part / "training" / ".staging" / units[0].key), instructions))
    collect._commit(writer, result, part / "training" / ".staging" / units[0].key)
    SplitWriter(part / "validation", one.as_dict())
    collect.collect(part, one, workers=1, instructions=instructions, embed=False)
    a, b = CalvinSplit(full / "training"), CalvinSplit(part / "training")
    assert ([(w.task, w.start, w.end, w.instruction) for w in a.windows]
            == [(w.task, w.start, w.end, w.instruction) for w in b.windows])
    assert len(a) == len(b) > 0
    for i in (0, len(a) - 1):
        np.testing.assert_array_equal(a.frame(i)["robot_obs"], b.frame(i)["robot_obs"])
        np.testing.assert_array_equal(a.frame(i)["rgb_static"], b.frame(i)["rgb_static"])


def test_a_larger_data_set_reusing_a_smaller_one_equals_one_built_from_scratch(tmp_path, instructions):
    small = _settings(tasks=("turn_on_led",), per_task=1, val_per_task=1)
    large = _settings(tasks=("turn_on_led",), per_task=2, val_per_task=1)
    collect.collect(tmp_path / "x1", small, workers=1, instructions=instructions, embed=False)
    collect.collect(tmp_path / "scratch", large, workers=1, instructions=instructions, embed=False)
    s = collect.collect(tmp_path / "x2", large, workers=1, instructions=instructions, embed=False,
                        reuse=tmp_path / "x1")
    assert s["reused_recordings"] == 2 and s["new_recordings"] == 1  # A's rep 0 and D's; A's rep 1 is recorded
    for split in ("training", "validation"):
        a, b = tmp_path / "scratch" / split, tmp_path / "x2" / split
        assert json.loads((a / "manifest.json").read_text()) == json.loads((b / "manifest.json").read_text())
        ra, rb = CalvinSplit(a), CalvinSplit(b)
        assert len(ra) == len(rb) > 0
        for i in range(len(ra)):
            for key in ("rgb_static", "rgb_gripper", "robot_obs", "rel_actions"):
                np.testing.assert_array_equal(ra.frame(i)[key], rb.frame(i)[key])
    # the source's frames are shared, not moved
    assert CalvinSplit(tmp_path / "x1" / "training").frame(0)["robot_obs"] is not None
    # a data set made with other settings than the sizes is refused, naming them
    with pytest.raises(ValueError, match=r"--reuse .*\(seed differ\)"):
        collect.collect(tmp_path / "y", collect.Settings(**{**large.__dict__, "seed": 3}), workers=1,
                        instructions=instructions, embed=False, reuse=tmp_path / "x1")
    assert not (tmp_path / "y").exists()  # checked before anything is written
    # another train instruction set (its digest in the settings): refused, saying which set to give
    with pytest.raises(ValueError, match=r"instructions differ.*give --instructions the set it was made with"):
        collect.collect(tmp_path / "y", collect.Settings(**{**large.__dict__, "instructions": "other"}), workers=1,
                        instructions=instructions, embed=False, reuse=tmp_path / "x1")


def test_a_recording_does_not_depend_on_what_the_worker_ran_before(tmp_path, monkeypatch, instructions):
    """A worker keeps one world per scene (collect._WORLDS) and the units it is handed depend on scheduling,
    so a unit recorded in a used world must come out exactly as in a new one. Recorded after itself, this
    unit used to drift by ~1e-5 (PyBullet keeps state that set_state does not reset; see DeskWorld.renew)."""
    monkeypatch.setattr(collect, "_WORLDS", {})
    settings = collect.Settings(seed=0, instructions="test", **collect.PRESETS["default"])
    unit = collect.Unit("validation", "D", "turn_off_lightbulb", 1)  # short (66 frames), and it used to drift
    runs = []
    try:
        for i in range(2):  # the first in a new world, the second in the same world after the first
            staging = tmp_path / str(i)
            result = collect.run_unit((settings, unit, str(staging), instructions))
            frames = [np.load(staging / f"{k:07d}.npz") for k in range(result["n_frames"])]
            runs.append((result, frames))
    finally:
        for world in collect._WORLDS.values():
            world.close()
    (first, frames0), (second, frames1) = runs
    assert first["n_frames"] == second["n_frames"] > 0
    assert ((first["windows"], first["attempts"], first["instructions"])
            == (second["windows"], second["attempts"], second["instructions"]))
    for k, (a, b) in enumerate(zip(frames0, frames1)):
        assert a.files == b.files
        for key in a.files:
            assert np.array_equal(a[key], b[key]), f"frame {k}: {key} differs after a recording in the same world"


@pytest.mark.slow
def test_a_recording_renders_as_in_a_new_world_after_one_that_left_the_lightbulb_on(tmp_path, monkeypatch,
                                                                                    instructions):
    """The cameras' render clients carried state across recordings: after A rotate_red_block_left (which
    ends turning the lightbulb on), A push_blue_block_right's static images differed from a new world's in
    9 values of one frame, so a data set depended on which recordings each worker ran (DeskWorld.renew)."""
    monkeypatch.setattr(collect, "_WORLDS", {})
    settings = collect.Settings(seed=0, instructions="test", **collect.PRESETS["default"])
    before, unit = (collect.Unit("training", "A", t, 0) for t in ("rotate_red_block_left", "push_blue_block_right"))
    digests = []
    try:
        for history in ([], [before]):
            for world in collect._WORLDS.values():
                world.close()
            collect._WORLDS.clear()
            for u in [*history, unit]:
                result = collect.run_unit((settings, u, str(tmp_path / u.key), instructions))
            digests.append(result["digest"])
    finally:
        for world in collect._WORLDS.values():
            world.close()
    assert digests[0] == digests[1]


def test_writer_reader_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    frames = [Frame(rng.normal(size=15), rng.normal(size=24), 1.0 if i < 3 else -1.0,
                    rng.integers(0, 255, (200, 200, 3), dtype=np.uint8),
                    rng.integers(0, 255, (84, 84, 3), dtype=np.uint8))
              for i in range(6)]
    rec = Recording(scene="B", frames=frames, windows=[Window("open_drawer", 1, 4)])
    w = SplitWriter(tmp_path / "training", {"s": 1})
    w.add("k0", rec, {"open_drawer": "pull the drawer open"})
    w.add("k0", rec, {"open_drawer": "pull the drawer open"})  # committed once only
    split = CalvinSplit(tmp_path / "training")
    assert len(split) == 6 and split.scene_info == {"B": [0, 5]}
    (win,) = split.windows
    assert (win.task, win.start, win.end, win.instruction, win.scene) == ("open_drawer", 1, 4,
                                                                          "pull the drawer open", "B")
    got = split.frame(2)
    np.testing.assert_array_equal(got["robot_obs"], frames[2].robot_obs)
    np.testing.assert_array_equal(got["rgb_gripper"], frames[2].rgb_gripper)
    np.testing.assert_array_equal(got["actions"][:6], frames[3].robot_obs[:6])


def test_real_calvin_scene_names_read_as_ours(tmp_path):
    rng = np.random.default_rng(0)
    frames = [Frame(rng.normal(size=15), rng.normal(size=24), 1.0, rng.integers(0, 255, (200, 200, 3), dtype=np.uint8),
                    rng.integers(0, 255, (84, 84, 3), dtype=np.uint8)) for _ in range(4)]
    w = SplitWriter(tmp_path / "training", {"s": 1})
    w.add("k0", Recording(scene="A", frames=frames, windows=[Window("open_drawer", 0, 3)]), {"open_drawer": "open it"})
    # as CALVIN's task_ABC_D/training holds it: calvin_scene_A, and no scene in the annotations
    np.save(tmp_path / "training" / "scene_info.npy", np.array({"calvin_scene_A": [0, 3]}, dtype=object))
    ann_path = tmp_path / "training" / "lang_annotations" / "auto_lang_ann.npy"
    ann = np.load(ann_path, allow_pickle=True).item()
    del ann["info"]["scene"]
    np.save(ann_path, np.array(ann, dtype=object))
    split = CalvinSplit(tmp_path / "training")
    assert split.scene_info == {"A": [0, 3]} and split.windows[0].scene == "A"


def test_the_manifest_holds_a_digest_of_each_recordings_frames(tmp_path):
    import json

    from policy.index import split_identity
    from sim.dataset import frames_digest

    rng = np.random.default_rng(1)
    frames = [Frame(rng.normal(size=15), rng.normal(size=24), 1.0, rng.integers(0, 255, (200, 200, 3), dtype=np.uint8),
                    rng.integers(0, 255, (84, 84, 3), dtype=np.uint8)) for _ in range(4)]
    idents, digests = [], []
    for name, change in (("a", False), ("b", True)):
        if change:  # one pixel of one frame differs
            frames[2].rgb_static[5, 5, 0] ^= 1
        SplitWriter(tmp_path / name, {"s": 1}).add("k", Recording(scene="A", frames=frames,
                                                                  windows=[Window("turn_on_led", 0, 3)]),
                                                   {"turn_on_led": "press the button"})
        (entry,) = json.loads((tmp_path / name / "manifest.json").read_text())["recordings"]
        split = CalvinSplit(tmp_path / name)
        stored = [dict(np.load(frame_path(tmp_path / name, i))) for i in range(len(split))]
        assert entry["digest"] == frames_digest(stored)  # what is on disk, read back
        digests.append(entry["digest"])
        idents.append(split_identity(tmp_path / name))
    assert digests[0] != digests[1] and idents[0] != idents[1]  # so a mask index keyed by it is not reused


def test_corrupt_or_missing_frame_is_a_clear_error(tmp_path):
    rec = Recording(scene="A", frames=[Frame(np.zeros(15), np.zeros(24), 1.0, np.zeros((200, 200, 3), np.uint8),
                                             np.zeros((84, 84, 3), np.uint8)) for _ in range(3)],
                    windows=[Window("turn_on_led", 0, 2)])
    SplitWriter(tmp_path / "training", {"s": 1}).add("k", rec, {"turn_on_led": "press the button"})
    split = CalvinSplit(tmp_path / "training")
    path = frame_path(tmp_path / "training", 1)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(CorruptFrame, match=r"episode_0000001.npz is corrupt or truncated"):
        split.frame(1)
    path.unlink()
    with pytest.raises(CorruptFrame, match=r"episode_0000001.npz is missing"):
        split.frame(1)


def test_refuses_a_foreign_or_differently_made_out_folder(tmp_path, instructions):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="holds something other than a data set"):
        collect.collect(foreign, _settings(), workers=1, instructions=instructions, embed=False)
    assert (foreign / "notes.txt").read_text() == "mine"
    other = tmp_path / "other"
    SplitWriter(other / "training", {**_settings(per_task=5).as_dict()})
    with pytest.raises(ValueError, match="made with other settings"):
        collect.collect(other, _settings(), workers=1, instructions=instructions, embed=False)


@pytest.mark.parametrize("argv, message", [
    (["--tasks", "fly_away"], "unknown task 'fly_away'"),
    (["--scenes", "Q"], "unknown scene 'Q'; choose one of: A, B, C, D"),
    (["--scenes", "A,D"], r"in both training and validation"),
    (["--preset", "huge"], "unknown preset 'huge'; choose one of: default, tiny"),
    (["--env", "mujoco"], "--env 'mujoco': choose one of calvin-like, calvin"),
])
def test_cli_rejects_bad_input(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as e:
        collect.main(["--out", str(tmp_path / "x"), *argv])
    assert e.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_reader_rejects_a_folder_that_is_not_a_split(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a CALVIN-layout split"):
        CalvinSplit(tmp_path)
    with pytest.raises(FileNotFoundError, match="neither training/ nor validation/"):
        open_dataset(tmp_path)


def test_cli_task_subset_with_extra_tasks_has_phrasings_for_them(tmp_path, monkeypatch):
    # extra tasks are drawn from every task, not only --tasks: their instructions must be there too
    seen = {}

    def spy(out, settings, workers, instructions, **kw):
        seen.update(instructions)
        return {"seconds": 0.0, "new_recordings": 0, "recordings": 0, "new_frames": 0, "new_windows": 0}

    monkeypatch.setattr(collect, "collect", spy)
    assert collect.main(["--out", str(tmp_path / "x"), "--tasks", "turn_on_led", "--extra-tasks", "1",
                         "--no-embed"]) == 0
    assert set(seen) == set(TASKS)
    seen.clear()
    assert collect.main(["--out", str(tmp_path / "y"), "--tasks", "turn_on_led", "--extra-tasks", "0",
                         "--no-embed"]) == 0
    assert set(seen) == {"turn_on_led"}


def test_segmentation_is_stored_beside_the_same_frames_and_feeds_the_oracle_index(tmp_path, instructions):
    """collect --segmentation stores each frame's part ids without changing the recording, and the
    oracle's index read from them equals the one rendered again from the stored states."""
    from policy.index import build_index, stored_segmentation

    plain, with_seg = tmp_path / "plain", tmp_path / "seg"
    collect.collect(plain, _settings(tasks=("open_drawer",), val_per_task=0), workers=1, instructions=instructions,
                    embed=False)
    collect.collect(with_seg, _settings(tasks=("open_drawer",), val_per_task=0, segmentation=True), workers=1,
                    instructions=instructions, embed=False)
    a, b = CalvinSplit(plain / "training"), CalvinSplit(with_seg / "training")
    assert not stored_segmentation(a) and stored_segmentation(b) and len(a) == len(b) > 0
    assert "segmentation" not in json.loads((plain / "training" / "manifest.json").read_text())["settings"]
    for i in range(len(a)):
        fa, fb = a.frame(i), b.frame(i)
        assert set(fb) - set(fa) == {"seg_static", "seg_gripper"}
        for k in fa:
            np.testing.assert_array_equal(fa[k], fb[k])
    ia = build_index(plain, "oracle", workers=1, cache=tmp_path / "index", quiet=True)
    ib = build_index(with_seg, "oracle", workers=1, cache=tmp_path / "index", quiet=True)
    assert ia.folder != ib.folder
    for k in ("static_bits", "gripper_bits"):
        bits = np.load(ib.folder / f"{k}.npy")
        assert bits.any()
        np.testing.assert_array_equal(np.load(ia.folder / f"{k}.npy"), bits)
    assert "--segmentation" in collect.command_for(with_seg, collect.recorded_settings(with_seg), 1)
