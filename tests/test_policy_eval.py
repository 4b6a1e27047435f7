"""The mask index, protocols and `python -m policy.eval` on the tiny data set (built once per run)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from policy.protocols import TIMING_FIELDS

from policy import eval as ev
from policy import runner
from policy import run_folder as rf
from policy.index import build_index
from policy.protocols import episodes
from policy.stats import wilson
from policy.summary import summarize
from sim.dataset import CalvinSplit
from tests.cli_helpers import exit_code


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("index")


def test_index_covers_every_training_window_and_is_cached(tiny, cache):
    root, _ = tiny
    ix = build_index(root, "hsv", cache=cache, quiet=True)
    train = CalvinSplit(root / "training")
    assert len(ix) == len(train.windows) and ix.rows == sum(len(w) for w in train.windows)
    assert ix.static_bits.shape[1] == 625 and ix.gripper_bits.shape[1] == 111
    assert ix.static_area.max() > 0 and {w.scene for w in ix.windows} == {"A"}
    stamp = (ix.folder / "meta.json").stat().st_mtime_ns
    again = build_index(root, "hsv", cache=cache, quiet=True)
    assert again.folder == ix.folder and (again.folder / "meta.json").stat().st_mtime_ns == stamp
    other = build_index(root, "hsv:positional=false", cache=cache, quiet=True)
    assert other.folder != ix.folder  # keyed by the segmenter's settings


@pytest.mark.slow
def test_index_built_by_two_workers_equals_the_in_process_build(tiny, tmp_path, monkeypatch):
    """Workers keep their segmenter across chunks and take the largest chunks first: the index is the same."""
    import policy.index as pi

    root, _ = tiny
    monkeypatch.setattr(pi, "CHUNK_WINDOWS", 1)  # one window per chunk: each worker runs several chunks
    one = build_index(root, "hsv", workers=1, cache=tmp_path / "one", quiet=True)
    two = build_index(root, "hsv", workers=2, cache=tmp_path / "two", quiet=True)
    assert [w.start for w in one.windows] == [w.start for w in two.windows]
    for k in ("static_bits", "gripper_bits", "static_area", "gripper_area", "actions", "robot_obs"):
        assert np.array_equal(getattr(one, k), getattr(two, k)), k


def test_index_build_resumes_from_finished_chunks(tiny, tmp_path, monkeypatch):
    import policy.index as pi

    root, _ = tiny
    monkeypatch.setattr(pi, "CHUNK_WINDOWS", 1)
    real, calls = pi._build_chunk, []

    def dies_after_one(job):
        if calls:
            raise KeyboardInterrupt
        calls.append(job)
        return real(job)

    monkeypatch.setattr(pi, "_build_chunk", dies_after_one)
    with pytest.raises(KeyboardInterrupt):
        build_index(root, "hsv", cache=tmp_path, quiet=True)
    (partial,) = tmp_path.glob("*.partial")
    first = calls[0][4].name
    assert [p.name for p in partial.iterdir()] == [first]
    monkeypatch.setattr(pi, "_build_chunk", lambda job: calls.append(job) or real(job))
    ix = build_index(root, "hsv", cache=tmp_path, quiet=True)
    assert len(calls) == 2 and calls[1][4].name != first  # only the missing chunk was built
    assert len(ix) == 2 and not partial.exists()
    # the build time counts both calls' chunks; the finishing call segmented one window
    b = ix.meta["build"]
    assert b["windows_built"] == 1 and b["chunks_timed"] == b["chunks"] == 2 and b["chunk_seconds"] > 0


def test_an_index_of_some_tasks_builds_only_theirs_and_the_full_one_reuses_it(tiny, tmp_path, monkeypatch):
    import policy.index as pi

    root, _ = tiny
    tasks = sorted({w.task for w in CalvinSplit(root / "training").windows})
    assert len(tasks) == 2
    real, calls = pi._build_chunk, []
    monkeypatch.setattr(pi, "_build_chunk", lambda job: calls.append(job) or real(job))
    some = build_index(root, "hsv", tasks=[tasks[1]], cache=tmp_path, quiet=True)
    assert [w.task for w in some.windows] == [tasks[1]] and some.meta["tasks"] == [tasks[1]]
    assert len(calls) == 1 and {w.task for w in calls[0][3]} == {tasks[1]}
    assert build_index(root, "hsv", tasks=[tasks[1]], cache=tmp_path, quiet=True).folder == some.folder  # cached
    full = build_index(root, "hsv", cache=tmp_path, quiet=True)
    assert len(calls) == 2 and {w.task for w in calls[1][3]} == {tasks[0]}  # the other task only
    assert full.folder != some.folder and full.meta["tasks"] is None and len(full) == 2
    mine = full.windows_for(tasks[1])[0]
    w = full.windows[mine]
    assert np.array_equal(full.static_bits[w.row:w.row + w.length], some.static_bits[:w.length])
    # with the full index built, a subset request gets it (it holds every task)
    assert build_index(root, "hsv", tasks=[tasks[0]], cache=tmp_path, quiet=True).folder == full.folder
    with pytest.raises(ValueError, match=r"task\(s\) open_window have no annotated window .* its tasks: "):
        build_index(root, "hsv", tasks=["open_window"], cache=tmp_path, quiet=True)


def test_block_variants_of_tasks():
    from policy.index import with_block_variants

    assert with_block_variants(["open_drawer", "lift_red_block_slider"]) == [
        "open_drawer", "lift_red_block_slider", "lift_blue_block_slider", "lift_pink_block_slider"]
    assert with_block_variants(["stack_block"]) == ["stack_block"]


def test_task_protocol_episodes_start_from_unseen_scene_d_demonstrations(tiny):
    root, _ = tiny
    test = {"open_drawer": ["open it", "pull the drawer"], "turn_on_led": ["led on"]}
    a = episodes("tasks", 3, 0, root, test, ("open_drawer", "turn_on_led"))
    b = episodes("tasks", 3, 0, root, test, ("open_drawer", "turn_on_led"))
    assert [e.as_dict() for e in a] == [e.as_dict() for e in b]
    assert [e.tasks for e in a] == [("open_drawer",)] * 3 + [("turn_on_led",)] * 3
    val = CalvinSplit(root / "validation")
    first = val.frame(val.windows_for("open_drawer", "D")[0].start, ("robot_obs",))["robot_obs"]
    assert np.array_equal(a[0].reset["robot_obs"], first) and a[0].instructions[0] in test["open_drawer"]
    with pytest.raises(ValueError, match="no scene-D demonstration of 'close_drawer'.*leave the task out with --tasks"):
        episodes("tasks", 1, 0, root, {"close_drawer": ["x"]}, ("close_drawer",))


def test_neutral_and_chain_episodes_follow_the_chains(tiny):
    from lang.instructions import TEST_PATH, load_instructions
    from sim.chains import chains

    root, _ = tiny
    test = load_instructions(TEST_PATH)
    neutral, chain = episodes("neutral", 6, 0, root, test), episodes("chains", 6, 0, root, test)
    ref = chains(n=6, seed=0)
    assert [e.tasks for e in neutral] == [c.tasks[:1] for c in ref]
    assert [e.tasks for e in chain] == [c.tasks for c in ref]
    assert all(e.reset == {"symbolic": c.state_index} for e, c in zip(chain, ref))
    with pytest.raises(ValueError, match="unknown protocol"):
        episodes("long", 1, 0, root, test)


def _run(root, out, *extra):
    return exit_code(ev.main, ["--segmenter", "hsv", "--data", str(root), "--tasks", "open_drawer,turn_on_led",
                               "--episodes", "1", "--max-steps", "4", "--routing", "task", "--out", str(out), *extra])


@pytest.mark.slow
def test_eval_cli_streams_resumes_and_summarises(tiny, tmp_path, monkeypatch, capsys):
    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "run"
    assert _run(root, out, "--videos", "1", "--workers", "1") == 0
    rows = [json.loads(x) for x in (out / rf.RESULT_FILE).read_text().splitlines()]
    assert sorted(r["id"] for r in rows) == [0, 1] and all(r["steps"] == [4] for r in rows)
    assert all(len(r["search_ms"]) == r["searches"] >= 1 for r in rows)  # each search's wall time, for the cost figures
    s = json.loads((out / "summary.json").read_text())
    for key in ("segmenter", "protocol", "episodes", "seed", "success_rate", "success_ci95", "per_task",
                "mean_steps_success", "seconds_per_episode", "wall_seconds", "steps_per_second"):
        assert key in s, key
    assert s["episodes"] == 2 and set(s["per_task"]) == {"open_drawer", "turn_on_led"}
    assert s["complete"] and s["planned_episodes"] == 2
    config = json.loads((out / "config.json").read_text())
    rf.write_summary(tmp_path / "partial", config, rows[:1], 1.0, 1, "hsv", [], planned=2)
    assert "PARTIAL: 1 of 2" in (tmp_path / "partial" / "summary.md").read_text()
    assert (out / "summary.md").read_text().startswith("# tasks protocol")
    assert (out / "videos" / "episode_00000.gif").stat().st_size > 0
    assert (out / "traces" / "episode_00000.png").is_file() and not (out / "videos" / "episode_00001.gif").exists()

    # a killed run leaves a half-written line: a rerun repairs it and adds nothing twice
    summary = (out / "summary.json").read_text()
    with open(out / rf.RESULT_FILE, "a") as f:
        f.write('{"id": 7, "tas')
    assert _run(root, out, "--videos", "1", "--workers", "1") == 0
    again = [json.loads(x) for x in (out / rf.RESULT_FILE).read_text().splitlines()]
    assert again == rows
    assert (out / "summary.json").read_text() == summary  # nothing ran: wall time and command stay as they were
    # a finished run is only re-read: its index is neither built nor loaded (a bare machine's cache is empty)
    import policy.index as pi

    def no_index(*a, **k):
        raise AssertionError("a finished run built its index")

    with monkeypatch.context() as m:
        m.setattr(pi, "build_index", no_index)
        capsys.readouterr()
        assert _run(root, out, "--videos", "1", "--workers", "1") == 0
        assert "2 already done; segmenter hsv, nothing left to run" in capsys.readouterr().err
    assert (out / "summary.json").read_text() == summary
    # a summary that is behind its episodes (killed before the last one was written) is rewritten
    stale = json.loads(summary) | {"episodes": 1}
    (out / "summary.json").write_text(json.dumps(stale))
    assert _run(root, out, "--videos", "1", "--workers", "1") == 0
    assert json.loads((out / "summary.json").read_text())["episodes"] == 2

    # the run records its data set's content; a folder written before that takes it on its next
    # read, and a data set with other frames (rebuilt on another machine, say) is refused
    cfg0 = json.loads((out / "config.json").read_text())
    assert set(cfg0["data_identity"]) == {"training", "validation"} and cfg0["data_identity"]["training"]["manifest"]
    (out / "config.json").write_text(json.dumps({k: v for k, v in cfg0.items() if k != "data_identity"}))
    assert _run(root, out, "--videos", "1", "--workers", "1") == 0
    assert json.loads((out / "config.json").read_text()) == cfg0
    capsys.readouterr()
    other = {**cfg0, "data_identity": {**cfg0["data_identity"], "training": {"manifest": "0" * 40}}}
    (out / "config.json").write_text(json.dumps(other))
    assert _run(root, out, "--videos", "1", "--workers", "1") == 2
    assert "data_identity differs" in capsys.readouterr().err
    (out / "config.json").write_text(json.dumps(cfg0))
    # other settings into the same folder are refused, naming what differs
    assert _run(root, out, "--videos", "1", "--max-steps", "5") == 2
    # a shift of the live cameras is part of the run's settings, and of its default folder name
    shifted = tmp_path / "run_noise"
    assert _run(root, shifted, "--workers", "1", "--shift", "noise:1") == 0
    cfg = json.loads((shifted / "config.json").read_text())
    assert cfg["shift"]["name"] == "noise:1" and cfg["shift"]["settings"] == {"noise_std": 6}
    assert json.loads((shifted / "summary.json").read_text())["shift"] == "noise:1" and config.get("shift") is None
    assert rf.default_out("hsv", "tasks", "ours", 1, shift="noise:1").endswith("-shiftnoise_1")
    # two worker processes give the same per-episode results as one
    out2 = tmp_path / "run2"
    assert _run(root, out2, "--workers", "2") == 0
    two = {r["id"]: r for r in map(json.loads, (out2 / rf.RESULT_FILE).read_text().splitlines())}
    for r in rows:
        a, b = dict(r), dict(two[r["id"]])
        for k in TIMING_FIELDS:
            a.pop(k, None), b.pop(k, None)
        assert a == b


def test_run_order_goes_rollout_by_rollout_in_the_tasks_protocol():
    from policy.protocols import Episode, run_order

    eps = [Episode(i, ("t",), ("x",), {}, 0, "") for i in range(6)]  # 3 tasks x 2 rollouts, ids task-major
    assert [e.id for e in sorted(eps, key=run_order("tasks", 2))] == [0, 2, 4, 1, 3, 5]
    assert [e.id for e in sorted(eps[::-1], key=run_order("neutral", 6))] == list(range(6))


def test_a_limited_run_holds_the_first_rollout_of_every_task_and_goes_on_later(tiny, tmp_path, monkeypatch, capsys):
    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "run"
    assert _run(root, out, "--episodes", "2", "--limit", "2", "--workers", "1") == 0
    first = [json.loads(x) for x in (out / rf.RESULT_FILE).read_text().splitlines()]
    assert sorted(r["id"] for r in first) == [0, 2]  # rollout 0 of both tasks
    s = json.loads((out / "summary.json").read_text())
    assert not s["complete"] and s["planned_episodes"] == 4
    assert "this time up to the first 2" in capsys.readouterr().err
    # the same folder without --limit: the run goes on to its full size, keeping what it held
    assert _run(root, out, "--episodes", "2", "--workers", "1") == 0
    rows = [json.loads(x) for x in (out / rf.RESULT_FILE).read_text().splitlines()]
    assert rows[:2] == first and sorted(r["id"] for r in rows) == [0, 1, 2, 3]
    assert json.loads((out / "summary.json").read_text())["complete"]


@pytest.mark.parametrize("args, message", [
    (["--segmenter", "nope"], "unknown segmenter"),
    (["--protocol", "long"], "unknown protocol"),
    (["--tasks", "fly"], "unknown task"),
    (["--episodes", "0"], "--episodes must be >= 1"),
    (["--limit", "0"], "--limit must be >= 1"),
    (["--search", "fast"], "unknown search preset"),
    (["--protocol", "chains", "--tasks", "open_drawer"], "--tasks applies"),
    (["--shift", "fog"], "--shift: unknown shift 'fog'; choose one of: "),
    (["--shift", "noise:3"], "severity '3'; choose one of: 1, 2"),
    (["--env", "mujoco"], "unknown env 'mujoco'; choose one of: calvin-like, calvin"),
])
def test_bad_arguments_are_clear_errors(args, message, capsys, tmp_path):
    assert exit_code(ev.main, [*args, "--data", str(tmp_path / "none")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "none").exists()  # nothing was built for a bad command


def test_summary_rates_intervals_and_chains():
    rows = [{"id": i, "tasks": ["open_drawer", "close_drawer", "turn_on_led", "turn_off_led", "move_slider_left"],
             "routed": ["open_drawer", "close_drawer", "turn_on_led", "turn_off_led", "move_slider_left"],
             "completed": c, "steps": [10] * c + ([360] if c < 5 else []),
             "failure": None if c == 5 else "subtask: not done in 360 steps", "seconds": 2.0, "searches": 3,
             "switches": 1, "success": c >= 1} for i, c in enumerate([0, 1, 2, 5])]
    s = summarize(rows, {"protocol": "chains"})
    assert s["success_rate"] == 0.75 and s["rates"] == [0.75, 0.5, 0.25, 0.25, 0.25]
    assert s["avg_len"] == pytest.approx(2.0) and s["per_task"]["open_drawer"] == 0.75
    assert s["mean_steps_success"] == 10 and s["failures"] == {"timeout": 3}
    lo, hi = wilson(75, 100)
    assert lo < 0.75 < hi and (round(lo, 3), round(hi, 3)) == (0.657, 0.825)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0)


@pytest.mark.slow
def test_policy_replays_a_demonstration_from_its_own_start_state(instructions, tmp_path):
    """With the demonstrations of the live scene in the index (an ablation: refused by default), the
    policy finds and copies them (success)."""
    from policy.config import parse_search
    from policy.protocols import Episode, run_episode
    from policy.search_policy import SearchPolicy
    from segmenters.registry import from_spec
    from sim.demos import collect
    from sim.env import CalvinLikeEnv

    settings = collect.Settings(train_scenes=("D",), val_scenes=(), per_task=1, val_per_task=0, extra_tasks=0,
                                tasks=("open_drawer", "turn_on_led"), seed=1, instructions="test")
    collect.collect(tmp_path / "d", settings, workers=1, instructions=instructions, embed=False)
    ix = build_index(tmp_path / "d", "hsv", cache=tmp_path / "cache", quiet=True)
    split = CalvinSplit(tmp_path / "d" / "training")
    env = CalvinLikeEnv("D", action_mode="mixed")
    # the live scene's own windows: refused (naming the scene and the data set) unless an ablation asks
    with pytest.raises(ValueError,
                       match=r"no scene left to search in the data set .*d \(training scenes: D; live scene D\)"):
        SearchPolicy(ix, from_spec("hsv"), parse_search("full"))
    with pytest.raises(ValueError, match=r"scene D is the live scene and the data set .*d holds windows of it"):
        SearchPolicy(ix, from_spec("hsv"), parse_search("full"), search_scenes=("D",))
    policy = SearchPolicy(ix, from_spec("hsv"), parse_search("full"), search_live=True)
    try:
        for k, w in enumerate(split.windows):
            f = split.frame(w.start, ("robot_obs", "scene_obs"))
            ep = Episode(k, (w.task,), (w.instruction,), {"robot_obs": f["robot_obs"], "scene_obs": f["scene_obs"]})
            first = run_episode(env, policy, ep, {w.instruction: w.task}, 2 * len(w))
            assert first.success, (w.task, first.failure)
            t0 = policy.trace[0]
            assert t0["window"] == k and (t0["score"] == pytest.approx(1.0) or t0["static_area"] == 0)
            again = run_episode(env, policy, ep, {w.instruction: w.task}, 2 * len(w))
            assert (again.steps, again.searches) == (first.steps, first.searches)  # deterministic
    finally:
        env.close()


def test_an_instruction_the_router_rejects_fails_the_episode_with_that_reason():
    from policy.protocols import Episode, run_episode
    from sim.env import CalvinLikeEnv

    class NeverCalled:
        def reset(self, *a, **k):
            raise AssertionError("the policy must not run for an unknown instruction")

    env = CalvinLikeEnv("D", action_mode="mixed")
    try:
        ep = Episode(0, ("open_drawer",), ("make me a sandwich",), {"symbolic": 0})
        r = run_episode(env, NeverCalled(), ep, {"make me a sandwich": "unknown"}, 10)
    finally:
        env.close()
    assert not r.success and "not understood" in r.failure and r.routed == ["unknown"]
    assert summarize([r.as_dict()], {"protocol": "neutral"})["failures"] == {"routing": 1}


def test_missing_or_unfinished_data_sets_are_built_first(tmp_path, monkeypatch, tiny):
    import shutil

    from sim.demos import collect

    calls = []
    monkeypatch.setattr(collect, "build", lambda out, settings, **kw: calls.append((str(out), settings, kw["workers"])))
    runner.ensure_data(tmp_path / "none", 2)  # the builder is called as a function, with the default preset
    assert calls == [(str(tmp_path / "none"), collect.default_settings(), 2)]
    root, _ = tiny
    runner.ensure_data(root, 1)
    assert len(calls) == 1 and collect.is_complete(root)  # complete: nothing to build
    cut = tmp_path / "cut"
    shutil.copytree(root, cut)
    man = json.loads((cut / "validation" / "manifest.json").read_text())
    man["recordings"] = man["recordings"][:-1]  # as if killed before the last recording
    (cut / "validation" / "manifest.json").write_text(json.dumps(man))
    assert collect.is_complete(cut) is False
    # an interrupted build is finished with its own settings, not the default preset's
    with pytest.raises(ValueError, match="instruction set of digest test"):
        runner.ensure_data(cut, 1)  # the fixture's instruction set is not the project's: say so, build nothing
    assert len(calls) == 1
    monkeypatch.setattr(collect, "_instructions", lambda path, settings: ({}, "test"))
    runner.ensure_data(cut, 1)
    out, settings, workers = calls[-1]
    assert out == str(cut) and workers == 1 and settings == collect.recorded_settings(cut)
    assert settings != collect.default_settings() and settings.instructions == str(collect.default_instructions_path())
    # the summary's command builds those settings again
    assert collect.parse_args(collect.command_for(cut, settings, 1).split()[3:])[1] == settings


def test_failures_of_misrouted_subtasks_count_as_routing():
    row = {"id": 0, "tasks": ["open_drawer"], "routed": ["close_drawer"], "completed": 0, "steps": [45],
           "failure": "subtask 1 (open_drawer): stuck: 4 exhaustion searches", "seconds": 1.0, "searches": 4,
           "switches": 4, "success": False}
    ok = {**row, "id": 1, "routed": ["open_drawer"]}
    assert summarize([row, ok], {"protocol": "neutral"})["failures"] == {"routing": 1, "gave up (stuck)": 1}


def test_rows_routed_by_an_older_router_run_again(tiny, tmp_path, monkeypatch):
    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "run"
    assert _run(root, out, "--workers", "1") == 0
    rows = (out / rf.RESULT_FILE).read_text().splitlines()
    old = json.loads(rows[0])
    old["routed"] = ["close_drawer"]  # what an earlier router said
    (out / rf.RESULT_FILE).write_text("\n".join([json.dumps(old), *rows[1:]]) + "\n")
    assert _run(root, out, "--workers", "1") == 0
    again = {r["id"]: r for r in map(json.loads, (out / rf.RESULT_FILE).read_text().splitlines())}
    first = {r["id"]: r for r in map(json.loads, rows)}
    assert sorted(again) == sorted(first)
    for i in first:
        a, b = dict(first[i]), dict(again[i])
        for k in TIMING_FIELDS:
            a.pop(k, None), b.pop(k, None)
        assert a == b
    (kept,) = (out / rf.STALE_FILE).read_text().splitlines()
    assert json.loads(kept)["routed"] == ["close_drawer"]


def test_only_reached_subtasks_count_when_checking_routes():
    row = {"instructions": ["a", "b", "c"], "routed": ["t1", "t2", "t3"], "completed": 1}
    assert rf.rerouted([row], {"a": "t1", "b": "t2", "c": "other"}) == []  # c was never reached
    assert rf.rerouted([row], {"a": "t1", "b": "x", "c": "t3"}) == [row]


# ------------------------------------------------------------------ live scene and searched scenes
@pytest.fixture(scope="module")
def two_scenes(tmp_path_factory, instructions):
    """Training scenes A and B, two tasks, no validation split: a held-out-training-scene fold."""
    from sim.demos import collect

    out = tmp_path_factory.mktemp("two") / "ab"
    settings = collect.Settings(train_scenes=("A", "B"), val_scenes=(), per_task=1, val_per_task=0, extra_tasks=0,
                                tasks=("open_drawer", "turn_on_led"), seed=0, instructions="test")
    collect.collect(out, settings, workers=1, instructions=instructions, embed=False)
    return out


@pytest.fixture(scope="module")
def two_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("two_cache")


def test_a_held_out_training_scene_is_live_and_its_windows_are_not_searched(two_scenes, two_cache, tmp_path,
                                                                             monkeypatch):
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(two_cache))
    eps = episodes("tasks", 1, 0, two_scenes, runner.instructions("train"), ("open_drawer", "turn_on_led"), "A")
    train = CalvinSplit(two_scenes / "training")
    starts = {w.start: w for w in train.windows}
    for e in eps:  # start states: scene A's own demonstrations, found in the training split
        assert e.source.startswith("training frame ")
        assert starts[int(e.source.split()[-1])].scene == "A"
    common = ["--data", str(two_scenes), "--tasks", "open_drawer,turn_on_led", "--episodes", "1", "--max-steps", "6",
              "--routing", "task", "--workers", "1", "--instructions", "train"]
    out = tmp_path / "foldA"
    assert ev.main([*common, "--scene", "A", "--out", str(out), "--videos", "2"]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["scene"] == "A" and config["search_scenes"] is None and config["instructions"] == "train"
    assert json.loads((out / "summary.json").read_text())["scene"] == "A"
    ix = build_index(two_scenes, "hsv", quiet=True)
    for k in (0, 1):  # every searched and tracked window is one of scene B's
        traces = json.loads((out / "traces" / f"episode_{k:05d}.json").read_text())["traces"]
        assert {ix.windows[r["window"]].scene for t in traces for r in t} == {"B"}
    # the same run by a scene file's path: the scene is resolved by name, and the run resumes
    scene_file = tmp_path / "A.json"
    from sim.scene_spec import BUILTIN_DIR

    scene_file.write_text((BUILTIN_DIR / "A.json").read_text())
    assert ev.main([*common, "--scene", str(scene_file), "--out", str(out), "--videos", "2"]) == 0
    assert len((out / rf.RESULT_FILE).read_text().splitlines()) == 2
    assert (rf.default_out("hsv", "tasks", "ours", 0, "A", ["B", "C"])
            == "runs/eval/hsv-tasks-ours-seed0-sceneA-searchBC")


def test_an_index_of_some_scenes_segments_only_theirs_and_a_run_searching_them_uses_it(two_scenes, tmp_path,
                                                                                       monkeypatch):
    import policy.index as pi

    real, calls = pi._build_chunk, []
    monkeypatch.setattr(pi, "_build_chunk", lambda job: calls.append(job) or real(job))
    some = build_index(two_scenes, "hsv", scenes=["B"], cache=tmp_path, quiet=True)
    assert {w.scene for w in some.windows} == {"B"} and some.meta["scenes"] == ["B"] and len(some) == 2
    assert {w.scene for job in calls for w in job[3]} == {"B"}
    assert build_index(two_scenes, "hsv", scenes=["B"], cache=tmp_path, quiet=True).folder == some.folder  # cached
    before = len(calls)
    full = build_index(two_scenes, "hsv", cache=tmp_path, quiet=True)  # its chunks are not the subset's
    assert {w.scene for w in full.windows} == {"A", "B"} and full.folder != some.folder
    assert {w.scene for job in calls[before:] for w in job[3]} == {"A", "B"}
    b = full.windows[[k for k, w in enumerate(full.windows) if w.scene == "B"][0]]
    same = [w for w in some.windows if w.start == b.start][0]
    assert np.array_equal(full.static_bits[b.row:b.row + b.length], some.static_bits[same.row:same.row + same.length])
    assert build_index(two_scenes, "hsv", scenes=["A", "B"], cache=tmp_path, quiet=True).folder == full.folder
    with pytest.raises(ValueError, match=r"scene\(s\) C have no annotated window .* its scenes: A, B"):
        build_index(two_scenes, "hsv", scenes=["C"], cache=tmp_path, quiet=True)
    # a run that searches B alone builds the B-only index
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "run_cache"))
    out = tmp_path / "foldA"
    assert ev.main(["--data", str(two_scenes), "--tasks", "open_drawer", "--episodes", "1", "--max-steps", "3",
                    "--routing", "task", "--workers", "1", "--instructions", "train", "--scene", "A",
                    "--search-scenes", "B", "--out", str(out)]) == 0
    built = [json.loads(m.read_text()) for m in (tmp_path / "run_cache" / "index").glob("*/meta.json")]
    assert [m["scenes"] for m in built] == [["B"]]


def test_searching_the_live_scene_is_refused_unless_asked_for(two_scenes, two_cache, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(two_cache))
    common = ["--data", str(two_scenes), "--tasks", "open_drawer", "--episodes", "1", "--max-steps", "3",
              "--routing", "task", "--workers", "1"]
    assert exit_code(ev.main, [*common, "--scene", "A", "--search-scenes", "A,B", "--out", str(tmp_path / "x")]) == 2
    assert "includes the live scene A: searching its windows is not zero-shot" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert exit_code(ev.main, [*common, "--scene", "A", "--search-scenes", "C", "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err
    assert "scene(s) C not in the data set" in err and "its training scenes: A, B" in err
    assert exit_code(ev.main, [*common, "--scene", "E"]) == 2
    assert "unknown scene 'E'; choose one of: A, B, C, D" in capsys.readouterr().err
    out = tmp_path / "ablation"
    assert ev.main([*common, "--scene", "A", "--search-scenes", "A", "--search-live-scene", "--out", str(out)]) == 0
    assert json.loads((out / "config.json").read_text())["search_live_scene"] is True


def test_a_data_path_that_does_not_exist_is_an_error_not_a_build(tmp_path, capsys, monkeypatch):
    from sim.demos import collect

    monkeypatch.setattr(collect, "build", lambda out, *a, **kw: pytest.fail(f"a build was started: {out}"))
    typo = tmp_path / "data" / "calvin_lik"
    assert exit_code(ev.main, ["--data", str(typo)]) == 2
    err = capsys.readouterr().err
    assert f"--data {typo}: no data set there" in err and f"python -m sim.demos.collect --out {typo}" in err
    assert "--build-data" in err and not typo.exists()
    calls = []

    def build(out, settings, **kw):
        calls.append((str(out), kw["workers"]))
        raise KeyboardInterrupt  # stop the run here: the build was asked for, which is the point

    monkeypatch.setattr(collect, "build", build)
    with pytest.raises(KeyboardInterrupt):  # asked for: the default preset is built there
        ev.main(["--data", str(typo), "--build-data", "--workers", "1"])
    assert calls == [(str(typo), 1)]


@pytest.mark.slow
def test_validation_protocol_leaves_one_training_scene_out(two_scenes, two_cache, tmp_path, monkeypatch, capsys):
    from policy import validate

    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(two_cache))
    out = tmp_path / "val"
    args = ["--folds", "A,B", "--protocols", "tasks", "--tasks", "open_drawer,turn_on_led", "--tasks-per", "1",
            "--max-steps", "6", "--workers", "1", "--data", str(two_scenes), "--out", str(out)]
    assert validate.main(args) == 0
    for fold, other in (("A", ["B"]), ("B", ["A"])):
        cfg = json.loads((out / f"{fold}-tasks" / "config.json").read_text())
        assert (cfg["scene"], cfg["search_scenes"], cfg["instructions"]) == (fold, other, "train")
    s = json.loads((out / "validation.json").read_text())
    assert s["folds"] == ["A", "B"] and s["smoke"] and s["complete"]
    per = [s["per_fold"][f]["tasks"] for f in ("A", "B")]
    assert [p["episodes"] for p in per] == [2, 2]
    assert s["pooled"]["tasks"]["episodes"] == 4
    assert s["pooled"]["tasks"]["successes"] == sum(p["successes"] for p in per)
    assert s["pooled"]["both"] == s["pooled"]["tasks"]
    md = (out / "validation.md").read_text()
    assert "SMOKE RUN" in md and "| **pooled** |" in md and "python -m policy.validate --folds A,B" in md
    keys = validate.outcomes(out, ("A", "B"), ("tasks",))
    assert sorted(keys) == ["A/tasks/0", "A/tasks/1", "B/tasks/0", "B/tasks/1"]
    before = (out / "A-tasks" / rf.RESULT_FILE).read_text()
    # resumed: nothing rerun
    assert validate.main(args) == 0 and (out / "A-tasks" / rf.RESULT_FILE).read_text() == before
    capsys.readouterr()
    assert exit_code(validate.main, [*args[:-2], "--folds", "A,D", "--out", str(tmp_path / "bad")]) == 2
    assert "scene D is held out" in capsys.readouterr().err and not (tmp_path / "bad").exists()


@pytest.mark.slow
def test_sweep_runs_each_value_pairs_it_with_the_base_and_chooses(two_scenes, two_cache, tmp_path, monkeypatch):
    from policy.tools import sweep

    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(two_cache))
    monkeypatch.setitem(sweep.GRID, "give_up", (0,))
    md = tmp_path / "validation.md"
    args = ["--fields", "give_up", "--references", "", "--folds", "A,B", "--protocols", "tasks", "--tasks",
            "open_drawer,turn_on_led", "--tasks-per", "1", "--max-steps", "6", "--workers", "1",
            "--data", str(two_scenes), "--runs", str(tmp_path / "runs"), "--out", str(md)]
    assert sweep.main(args) == 0
    p = json.loads(md.with_suffix(".json").read_text())
    names = [r["spec"] for r in p["settings"]]
    assert names[:2] == ["ours_dev", "ours_dev:give_up=0"]
    base, var = p["settings"][0], p["settings"][1]
    assert base["pooled"]["tasks"]["episodes"] == var["pooled"]["tasks"]["episodes"] == 4
    v = var["vs_base"]
    assert v["paired"] == 4 and 0.0 <= v["p"] <= 1.0
    assert v["diff"] == pytest.approx((var["pooled"]["both"]["successes"] - base["pooled"]["both"]["successes"]) / 4)
    assert p["chosen"]["give_up"] in (0, 3)
    if p["chosen"]["give_up"] == 0:  # a changed choice: the validated preset ran too
        assert p["validated_spec"] == "ours_dev:give_up=0"
    assert p["smoke"] and "SMOKE RUN" in md.read_text() and md.with_suffix(".png").is_file()
    rows_before = (tmp_path / "runs" / "hsv-ours_dev-seed0" / "A-tasks" / rf.RESULT_FILE).read_text()
    assert sweep.main([*args, "--report-only"]) == 0  # the report of what has run, nothing run again
    again = json.loads(md.with_suffix(".json").read_text())
    assert [r["pooled"] for r in again["settings"]] == [r["pooled"] for r in p["settings"]]
    assert (tmp_path / "runs" / "hsv-ours_dev-seed0" / "A-tasks" / rf.RESULT_FILE).read_text() == rows_before
    assert exit_code(sweep.main, ["--fields", "nope", "--report-only"]) == 2
    # on another machine the run folders are gone: the report's kept outcomes stand, nothing runs again
    import shutil

    shutil.rmtree(tmp_path / "runs")
    assert sweep.main(args) == 0
    assert not (tmp_path / "runs").exists()
    kept = json.loads(md.with_suffix(".json").read_text())
    assert [r["pooled"] for r in kept["settings"]] == [r["pooled"] for r in p["settings"]]
    assert kept["settings"][1]["vs_base"] == p["settings"][1]["vs_base"]
    assert len(kept["settings"][0]["outcomes"]) == 4
    # a base preset whose values changed since gives every spec another meaning: nothing is kept
    assert sweep.kept_rows(md.with_suffix(".json"), kept["protocol"], kept["base_config"])
    assert sweep.kept_rows(md.with_suffix(".json"), kept["protocol"], {**kept["base_config"], "give_up": 9}) == {}


def test_the_ours_preset_holds_the_values_the_committed_sweep_validated():
    from policy.config import PRESETS, parse_search

    report = json.loads((Path(__file__).parents[1] / "results" / "validation.json").read_text())
    assert report["base"] == "ours_dev" and parse_search("ours_dev").as_dict() == report["base_config"]
    assert report["validated_spec"].startswith("ours_dev:")
    assert parse_search(report["validated_spec"]) == PRESETS["ours"]


def test_sweep_specs_and_mcnemar():
    from policy.tools import sweep

    assert sweep.spec_of("ours", {"alpha": 0.8}) == "ours:alpha=0.8"
    assert sweep.spec_of("ours:alpha=0.8", {"alpha": 0.99, "lost_search": False}) == "ours:alpha=0.99,lost_search=false"
    sets = sweep.settings("ours_dev", ["give_up", "lost_search"], ["paper"])
    assert [s["spec"] for s in sets] == ["ours_dev", "ours_dev:give_up=0", "ours_dev:give_up=6",
                                         "ours_dev:lost_search=false", "paper"]
    assert [s["spec"] for s in sweep.settings("ours", ["give_up"], [])] == ["ours", "ours:give_up=6"]  # ours: 0
    a = {f"k{i}": i < 10 for i in range(20)}
    b = {f"k{i}": i < 18 for i in range(20)}
    m = sweep.mcnemar(a, b)
    assert (m["paired"], m["only_base"], m["only_this"]) == (20, 0, 8) and m["diff"] == pytest.approx(0.4)
    assert m["p"] == pytest.approx(2 * 0.5 ** 8)
    assert sweep.mcnemar(a, a)["p"] == 1.0


def test_a_scene_given_as_a_json_path_resolves_by_name_in_the_run_and_its_workers(tmp_path, monkeypatch):
    from policy.protocols import scene_name
    from sim.scene_spec import BUILTIN_DIR, load_scene

    monkeypatch.setenv("SIM_SCENE_PATH", "")
    data = json.loads((BUILTIN_DIR / "D.json").read_text())
    (tmp_path / "E.json").write_text(json.dumps({**data, "name": "E"}))
    assert scene_name(str(tmp_path / "E.json")) == "E" and load_scene("E").name == "E"  # workers inherit the path
    (tmp_path / "F.json").write_text(json.dumps({**data, "name": "G"}))
    with pytest.raises(ValueError, match="holds scene 'G': name the file G.json"):
        scene_name(str(tmp_path / "F.json"))


def test_the_calvin_env_when_missing_says_how_to_install_it(monkeypatch, capsys, tmp_path):
    import sim.calvin

    monkeypatch.setattr(sim.calvin, "calvin_missing", lambda: "the module 'calvin_env' is not installed; install it")
    assert exit_code(ev.main, ["--env", "calvin", "--data", str(tmp_path / "none")]) == 2
    assert "--env calvin: the module 'calvin_env' is not installed" in capsys.readouterr().err
