"""The typed evaluation API (EvalConfig, run_eval), the policy and protocol registries with a toy policy
and a toy protocol run through eval, compare and report, and the run-folder defects fixed with them."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest

from policy import eval as ev
from policy import run_folder as rf
from policy.base import Policy
from policy.eval_config import ConfigError, EvalConfig
from policy.policies import PolicyKind, PolicySetup, Prepared, register_policy, unregister_policy
from tests.cli_helpers import exit_code


# ----------------------------------------------------------------------------------------- a toy policy
class StillPolicy(Policy):
    """Keeps the arm where it is: one zero relative action per step."""

    def reset(self, task, obs, instruction=""):
        self.trace = []

    def act(self, obs):
        self.trace.append({})
        return np.array([0, 0, 0, 0, 0, 0, 1], float), "relative"


@dataclass(frozen=True)
class StillSetup(PolicySetup):
    kind = "still"
    reach: int = 0

    def record(self):
        return {"segmenter": "none", "segmenter_identity": {}, "search": "none", "search_config": {},
                "policy_identity": {"name": "still", "reach": self.reach}}

    def label(self):
        return "still"

    def folder_parts(self):
        return "still", "none"

    def prepare(self, cfg, data, *, scene, tasks, search_scenes, todo):
        return Prepared(("A",), "policy still (keeps the arm where it is)")

    def make(self, prepared, *, scene, search_scenes, search_live):
        return StillPolicy()


class StillKind(PolicyKind):
    name = "still"
    learned = True
    options = {}

    def parse(self, cfg):
        return StillSetup()


@pytest.fixture
def still():
    register_policy("still", StillKind)
    yield
    unregister_policy("still")


@pytest.fixture
def pairs():
    """A toy protocol: chains of two subtasks from the symbolic start states."""
    from policy.protocols import Protocol, _chain_episodes, register_protocol, unregister_protocol

    register_protocol(Protocol("pairs", 2, _chain_episodes, subtasks=2, title="pairs", unit="pairs"))
    yield
    unregister_protocol("pairs")


# ----------------------------------------------------------------------------------------- EvalConfig
def test_a_config_round_trips_through_argv_and_mappings():
    for cfg in (EvalConfig(), EvalConfig(policy="lcbc", protocol="neutral", episodes=5),
                EvalConfig(segmenter="fastsam:weights=sim_rand", tasks=("open_drawer",), search_scenes=("A", "B"),
                           search_live_scene=True, limit=3, shift="noise:1", seed=1)):
        assert EvalConfig.from_argv(cfg.as_argv()) == cfg
        assert EvalConfig.from_dict(cfg.as_dict()) == cfg
    # TOML's spellings: dashes, lists, booleans as text of the one vocabulary
    cfg = EvalConfig.from_dict({"search-scenes": ["B", "C"], "search_live_scene": "true", "episodes": "3"})
    assert cfg.search_scenes == ("B", "C") and cfg.search_live_scene is True and cfg.episodes == 3
    assert "--segmenter hsv" in EvalConfig().command() and "--protocol tasks" in EvalConfig().command()


def test_bad_settings_name_the_value_and_the_choices():
    with pytest.raises(ConfigError, match=r"unknown setting 'segmentr'; valid: policy, segmenter"):
        EvalConfig.from_dict({"segmentr": "hsv"})
    with pytest.raises(ConfigError, match=r"search_live_scene='maybe' must be true or false"):
        EvalConfig.from_dict({"search_live_scene": "maybe"})
    with pytest.raises(ConfigError, match=r"episodes must be a whole number, got 'ten'"):
        EvalConfig.from_dict({"episodes": "ten"})
    with pytest.raises(ConfigError, match=r"unknown policy 'bc'; choose one of: search, lcbc"):
        EvalConfig(policy="bc").resolve()
    with pytest.raises(ConfigError, match=r"unknown protocol 'chain'; choose one of: tasks, neutral, chains"):
        EvalConfig(protocol="chain").resolve()
    with pytest.raises(ConfigError, match=r"--weights applies to --policy lcbc only, not search"):
        EvalConfig(weights="w.pt").resolve()
    with pytest.raises(ConfigError, match=r"unknown search preset 'our'; choose one of: paper, full"):
        EvalConfig(search="our").resolve()
    with pytest.raises(ConfigError, match=r"--tasks applies to a per-task protocol \(tasks\), not neutral"):
        EvalConfig(protocol="neutral", tasks=("open_drawer",)).resolve()


def test_each_spec_is_parsed_once_per_process(tiny, monkeypatch):
    import segmenters.registry as reg
    from policy import runner

    calls = []
    real = reg.from_spec
    monkeypatch.setattr(reg, "from_spec", lambda spec: calls.append(spec) or real(spec))
    root, _ = tiny
    run = EvalConfig(data=str(root), segmenter="hsv:positional=false", workers=1).resolve()
    runner._remember(run)
    assert runner.policy_setup(run.cfg.with_(workers=2, out="elsewhere")) is run.setup  # how a run is made: same
    assert calls == ["hsv:positional=false"]


# ----------------------------------------------------------------------------------------- defects
def test_an_out_that_names_a_file_is_a_clear_error_and_the_file_is_kept(tiny, tmp_path, capsys):
    root, _ = tiny
    f = tmp_path / "notes.txt"
    f.write_text("mine")
    assert exit_code(ev.main, ["--data", str(root), "--out", str(f), "--workers", "1"]) == 2
    assert f"--out {f} is a file, not a run folder" in capsys.readouterr().err
    assert f.read_text() == "mine"


def test_an_instruction_routed_to_a_task_without_windows_fails_that_episode_and_the_run_goes_on(
        tiny, tmp_path, monkeypatch):
    from policy import runner

    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    real = runner.routes_of

    def misroute(eps, routing):  # the router sends open_drawer's instruction to a task the data set never recorded
        routes = real(eps, routing)
        return {i: ("stack_block" if t == "open_drawer" else t) for i, t in routes.items()}

    monkeypatch.setattr(runner, "routes_of", misroute)
    out = tmp_path / "run"
    assert ev.main(["--data", str(root), "--tasks", "open_drawer,turn_on_led", "--episodes", "1", "--max-steps", "3",
                    "--routing", "task", "--workers", "1", "--out", str(out)]) == 0
    rows = {r["tasks"][0]: r for r in rf.read_rows(out / rf.RESULT_FILE)}
    assert set(rows) == {"open_drawer", "turn_on_led"}  # both ran
    bad = rows["open_drawer"]
    assert bad["routed"] == ["stack_block"] and bad["failure_kind"] == "routing"
    assert "no demonstration of task 'stack_block'" in bad["failure"]


# ----------------------------------------------------------------------------------------- toy parts
def test_a_toy_policy_and_a_toy_protocol_run_through_eval_compare_and_report(still, pairs, tiny, tmp_path,
                                                                             monkeypatch):
    from policy.tools import compare, report

    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    common = ["--protocol", "pairs", "--data", str(root), "--episodes", "2", "--max-steps", "3", "--routing", "task",
              "--workers", "1"]
    toy, hsv = tmp_path / "still-pairs", tmp_path / "hsv-pairs"
    assert ev.main(["--policy", "still", *common, "--out", str(toy)]) == 0
    assert ev.main(["--segmenter", "hsv", "--search", "ours", *common, "--out", str(hsv)]) == 0
    cfg = json.loads((toy / "config.json").read_text())
    assert cfg["policy"] == "still" and cfg["policy_identity"] == {"name": "still", "reach": 0}
    rows = rf.read_rows(toy / rf.RESULT_FILE)
    assert len(rows) == 2 and all(len(r["tasks"]) == 2 for r in rows)  # two subtasks each
    s = json.loads((toy / "summary.json").read_text())
    assert s["complete"] and len(s["rates"]) == 2 and "avg_len" in s  # a chained protocol's metrics
    assert ev.main(["--policy", "still", *common, "--out", str(toy)]) == 0  # resumes: nothing twice
    assert len(rf.read_rows(toy / rf.RESULT_FILE)) == 2
    # compare: the toy protocol's own heading, unit and chain lengths
    assert compare.main([str(toy), str(hsv), "--subset", "pairs=2", "--out", str(tmp_path / "cmp.md")]) == 0
    md = (tmp_path / "cmp.md").read_text()
    assert "pairs: average length (2 pairs)" in md and "pairs: 1 / 2 in a row" in md and "| still |" in md
    assert "the first 2 pairs" in md and "| pairs | hsv vs still | 2 |" in md
    # report: one row per run
    assert report.main([str(toy), str(hsv), "--out", str(tmp_path / "rep")]) == 0
    table = (tmp_path / "rep" / "comparison.md").read_text()
    assert table.count("| pairs |") == 2
