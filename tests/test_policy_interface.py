"""One Policy interface for the protocols, typed failure kinds, the typed run config, the factory."""

from __future__ import annotations

import json

import numpy as np
import pytest

from policy.base import FailureKind, Policy
from policy.run_config import RunConfig


class Still(Policy):
    """A policy that holds the arm still, and gives up after ``give_up`` steps when asked to."""

    def __init__(self, give_up: int | None = None) -> None:
        self.give_up = give_up

    def reset(self, task, obs, instruction=""):
        self.trace, self.gave_up, self.home = [], None, np.asarray(obs["robot_obs"][:6], dtype=float)

    def act(self, obs):
        self.trace.append({"step": len(self.trace)})
        if self.give_up is not None and len(self.trace) >= self.give_up:
            self.gave_up = "bored"
        return np.concatenate([self.home, [1.0]]), "absolute"


def test_protocols_drive_any_policy_and_type_its_failures():
    from policy.protocols import Episode, run_episode
    from sim.env import CalvinLikeEnv

    env = CalvinLikeEnv("A", action_mode="mixed")
    try:
        ep = Episode(0, ("open_drawer",), ("open the drawer",), {"symbolic": 0})
        r = run_episode(env, Still(), ep, {"open the drawer": "open_drawer"}, 5)
        assert not r.success and r.failure_kind == FailureKind.TIMEOUT.value and r.steps == [5]
        r = run_episode(env, Still(give_up=2), ep, {"open the drawer": "open_drawer"}, 5)
        assert r.failure_kind == FailureKind.GAVE_UP.value and "bored" in r.failure
        # misrouted: routing, whatever ended it
        r = run_episode(env, Still(), ep, {"open the drawer": "close_drawer"}, 3)
        assert r.failure_kind == FailureKind.ROUTING.value
        r = run_episode(env, Still(), ep, {"open the drawer": "unknown"}, 3)
        assert r.failure_kind == FailureKind.ROUTING.value and r.steps == []
        assert FailureKind.of_row(r.as_dict()) is FailureKind.ROUTING
        # a policy with nothing to follow for the subtask (its reset raises NoDemonstration) fails it, no crash
        r = run_episode(env, NoData(), ep, {"open the drawer": "open_drawer"}, 5)
        assert not r.success and r.failure_kind == FailureKind.NO_DEMONSTRATION.value and r.steps == [0]
        assert "subtask 1 (open_drawer): nothing for open_drawer" in r.failure
        assert FailureKind.of_row(r.as_dict()) is FailureKind.NO_DEMONSTRATION
        two = Episode(1, ("open_drawer", "close_drawer"), ("open the drawer", "close the drawer"), {"symbolic": 0})
        r = run_episode(env, NoData(), two, {"open the drawer": "close_drawer", "close the drawer": "close_drawer"}, 5)
        assert r.failure_kind == FailureKind.ROUTING.value and "(routed to close_drawer)" in r.failure
    finally:
        env.close()


class NoData(Still):
    def reset(self, task, obs, instruction=""):
        from policy.base import NoDemonstration

        raise NoDemonstration(f"nothing for {task}")


@pytest.mark.parametrize("failure, kind", [
    ("subtask 1 (open_drawer): not done in 360 steps", FailureKind.TIMEOUT),
    ("subtask 1 (open_drawer): physics blow-up: nan at step 3", FailureKind.PHYSICS),
    ("subtask 1 (open_drawer): stuck: 4 exhaustion searches at step 9", FailureKind.GAVE_UP),
    ("subtask 1 (open_drawer): invalid action at step 2: out of range", FailureKind.INVALID_ACTION),
    ("instruction 'x' not understood (routed to unknown)", FailureKind.ROUTING),
])
def test_rows_written_before_the_kind_field_are_read_by_their_message(failure, kind):
    row = {"tasks": ["open_drawer"], "routed": ["open_drawer"], "completed": 0, "failure": failure}
    assert FailureKind.of_row(row) is kind
    assert FailureKind.of_row({**row, "failure": None}) is None


def _cfg(**kw) -> RunConfig:
    base = dict(segmenter="hsv", segmenter_identity={"name": "hsv"}, protocol="tasks", episodes_arg=10, max_steps=360,
                search="ours", search_config={"alpha": 0.9}, seed=1, routing="router", data="/d")
    return RunConfig(**{**base, **kw})


def test_run_config_round_trips_and_reads_older_files():
    from policy.config import SearchConfig

    cfg = _cfg(tasks=["open_drawer"], search_scenes=["B", "C"], search_config=SearchConfig().as_dict())
    again = RunConfig.from_json(json.loads(json.dumps(cfg.as_json())))
    assert again == cfg and again.tasks == ("open_drawer",) and cfg.differences(again) == []
    old = cfg.as_json()
    for k in ("scene", "search_scenes", "search_live_scene", "instructions"):  # a folder written before these existed
        old.pop(k)
    old["search_config"].pop("give_up")  # and before a search option existed
    read = RunConfig.from_json(old)
    assert read.scene == "D" and read.instructions == "test" and read.search_config["give_up"] == 0
    assert read.differences(cfg) == ["search_scenes"]
    assert _cfg().differences(_cfg(seed=0, scene="A")) == ["scene", "seed"]
    with pytest.raises(ValueError, match="not a policy.eval config"):
        RunConfig.from_json({"episodes": 3})


def test_the_data_set_s_content_is_part_of_a_run_once_recorded():
    from policy.run_config import same_data

    ident = {"training": {"manifest": "a"}, "validation": {"manifest": "b"}}
    other = {"training": {"manifest": "c"}, "validation": {"manifest": "b"}}
    assert _cfg().differences(_cfg(data_identity=ident)) == []  # an older folder (or one before the data is built)
    assert _cfg(data_identity=ident).differences(_cfg(data_identity=other)) == ["data_identity"]
    assert RunConfig.from_json(_cfg(data_identity=ident).as_json()).data_identity == ident
    assert same_data({"data_identity": ident}, {"data_identity": json.loads(json.dumps(ident))}) is True
    assert same_data({"data_identity": ident}, {"data_identity": other}) is False
    assert same_data({}, {"data_identity": ident}) is None


def test_a_run_is_tied_only_to_the_splits_it_reads():
    from policy.run_config import read_splits, same_data

    assert read_splits("neutral", learned=False) == read_splits("chains", learned=False) == ("training",)
    assert read_splits("tasks", learned=False) == read_splits("tasks", learned=True) == ("training", "validation")
    # a learned policy starts neutral episodes and chains from symbolic states: no split is read, so its
    # runs resume, and pair with search runs, on a data set rebuilt on another machine
    assert read_splits("neutral", learned=True) == read_splits("chains", learned=True) == ()
    search = {"data_identity": {"training": {"manifest": "a"}}}
    assert same_data({"data_identity": {}}, search) is True
    assert same_data({"data_identity": {"training": {"manifest": "a"}, "validation": {"manifest": "x"}}},
                     search) is True
    assert same_data({"data_identity": {"training": {"manifest": "c"}}}, search) is False


def test_the_factory_builds_what_eval_and_the_benchmarks_run(tiny, tmp_path):
    from policy.factory import make_env, make_policy
    from policy.index import build_index
    from policy.search_policy import SearchPolicy
    from segmenters.registry import from_spec

    root, _ = tiny
    ix = build_index(root, "hsv", cache=tmp_path, quiet=True)
    seg = from_spec("oracle")
    pol = make_policy("search", index=ix.folder, segmenter=seg, search="ours:alpha=0.8", scene="D")
    assert isinstance(pol, Policy) and isinstance(pol, SearchPolicy)
    assert pol.config.alpha == 0.8 and pol.search_scenes == ("A",)
    env = make_env("D", seg)
    try:
        assert env.segmentation  # the oracle reads ground-truth segmentation
    finally:
        env.close()
    with pytest.raises(ValueError, match="unknown policy 'bc'; choose one of: search, lcbc"):
        make_policy("bc", index=ix.folder, segmenter=seg)
    with pytest.raises(ValueError, match="the search policy needs an index"):
        make_policy("search", segmenter=seg)


def test_every_console_script_names_a_main_function():
    import importlib
    import tomllib
    from pathlib import Path

    scripts = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]["scripts"]
    assert {"policy-eval", "policy-validate", "sim-collect", "lang-route"} <= set(scripts)
    for name, target in scripts.items():
        module, _, func = target.partition(":")
        assert callable(getattr(importlib.import_module(module), func)), name


from policy.policies.base import PolicyKind  # noqa: E402


class Configured(PolicyKind):
    """A toy kind run through configs only (no ``build``)."""

    name = "configured"

    def parse(self, cfg):
        raise NotImplementedError


def test_make_policy_asks_the_registry():
    """make_policy has no per-kind branch: an unknown kind names the choices; a kind that offers no
    ``build`` says it runs through configs only; the shipped learned baseline builds by name."""
    import pytest

    from policy.factory import make_policy
    from policy.lcbc.policy import LCBCPolicy
    from policy.policies import register_policy, unregister_policy

    with pytest.raises(ValueError, match="unknown policy 'nope'; choose one of: search, lcbc"):
        make_policy("nope")
    register_policy("configured", Configured)
    try:
        with pytest.raises(TypeError, match="'configured' is built through policy.runner.run_eval only"):
            make_policy("configured")
    finally:
        unregister_policy("configured")
    assert isinstance(make_policy("lcbc", scene="D"), LCBCPolicy)
    with pytest.raises(ValueError, match="needs an index"):
        make_policy("search", scene="D")
