"""policy.tools.search_ac: search settings pooled over the A-C folds and paired with a base."""

from __future__ import annotations

import json

import pytest

from policy.tools import search_ac


def _run(root, name, search, scene, protocol, outcomes):
    folder = root / name
    folder.mkdir(parents=True)
    cfg = {"search": search, "scene": scene, "protocol": protocol, "episodes_arg": len(outcomes),
           "tasks": None, "segmenter": "hsv", "seed": 0}
    if protocol == "tasks":
        cfg["episodes_arg"] = 1  # one per task: 34 planned, fewer held (a partial run)
    (folder / "config.json").write_text(json.dumps(cfg))
    rows = [{"id": i, "success": bool(o), "completed": int(o), "searches": 10, "failure_kind": None if o else "timeout"}
            for i, o in enumerate(outcomes)]
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return name, folder


def test_settings_pool_their_folds_and_pair_with_the_base(tmp_path):
    runs = []
    for scene in "ABC":
        runs.append(_run(tmp_path, f"ours/{scene}-neutral", "ours", scene, "neutral", [1, 0, 0, 1]))
        runs.append(_run(tmp_path, f"dwell/{scene}-neutral", "ours:min_dwell=8", scene, "neutral", [1, 1, 1, 1]))
        runs.append(_run(tmp_path, f"paper/{scene}-neutral", "paper", scene, "neutral", [0, 0, 0, 1]))
        runs.append(_run(tmp_path, f"ours/{scene}-chains", "ours", scene, "chains", [1, 0, 1]))
        runs.append(_run(tmp_path, f"dwell/{scene}-chains", "ours:min_dwell=8", scene, "chains", [1, 1, 1]))
    runs.append(_run(tmp_path, "ours/A-tasks", "ours", "A", "tasks", [1, 1]))
    out = tmp_path / "res" / "search_ac.md"
    written = search_ac.experiment_report(runs, out, {"base": "ours", "references": ["paper"]}, "made by me")
    assert written == [out, out.with_suffix(".json")]
    rows = {r["label"]: r for r in json.loads(out.with_suffix(".json").read_text())["rows"]}
    dwell = rows["ours:min_dwell=8"]
    assert dwell["neutral"] == {"successes": 12, "episodes": 12} and dwell["kind"] == "candidate"
    assert (dwell["vs_base"]["only_a"], dwell["vs_base"]["only_b"]) == (6, 0)  # 2 episodes x 3 folds
    assert dwell["vs_base"]["p_holm"] == dwell["vs_base"]["p"]  # one candidate
    assert dwell["chains_vs_base"]["diff"] == pytest.approx(1 / 3)
    assert rows["paper"]["kind"] == "reference" and "p_holm" not in rows["paper"]["vs_base"]
    assert rows["ours"]["kind"] == "base" and not rows["ours"]["complete"]  # its tasks run holds 2 of 34
    md = out.read_text()
    assert "`ours` (partial)" in md and "| `ours:min_dwell=8` | candidate |" in md and "(unadj.)" in md


def test_a_run_in_scene_d_or_a_missing_base_is_refused(tmp_path):
    d = [_run(tmp_path, "x/D-neutral", "ours", "D", "neutral", [1])]
    with pytest.raises(ValueError, match="a run in scene D"):
        search_ac.experiment_report(d, tmp_path / "r.md", {}, "me")
    a = [_run(tmp_path, "x/A-neutral", "paper", "A", "neutral", [1])]
    with pytest.raises(ValueError, match="the base setting 'ours' has no run; settings: paper"):
        search_ac.experiment_report(a, tmp_path / "r.md", {}, "me")


def test_the_preset_rule_joins_single_field_winners_only_when_every_row_is_complete(tmp_path):
    def rows(n):
        runs = []
        for scene in "ABC":
            runs.append(_run(tmp_path / str(n), f"ours/{scene}", "ours", scene, "neutral", [0] * 20))
            runs.append(_run(tmp_path / str(n), f"dwell/{scene}", "ours:min_dwell=8", scene, "neutral", [1] * 20))
            runs.append(_run(tmp_path / str(n), f"flat/{scene}", "ours:flat_search=10", scene, "neutral", [0] * 20))
            runs.append(_run(tmp_path / str(n), f"both/{scene}", "ours:min_dwell=8,flat_search=10", scene,
                             "neutral", [1] * 20))
        return search_ac.compare(search_ac.collect(runs), "ours")

    chosen = search_ac.choose(rows(0), "ours")
    assert chosen == {"spec": "ours:min_dwell=8", "joined": ["min_dwell"], "why": "the rule"}
    partial = rows(1)
    partial[0]["complete"] = False
    assert search_ac.choose(partial, "ours")["spec"] is None


def test_a_setting_with_planned_runs_not_kept_is_not_complete(tmp_path):
    """Every kept run of a setting can be complete while a planned fold has not started: policy.experiment
    passes the planned runs with nothing kept, and those settings stay partial, so no preset is chosen."""
    runs = [_run(tmp_path, f"{name}/A", spec, "A", "neutral", [1, 0, 1])
            for name, spec in (("ours", "ours"), ("dwell", "ours:min_dwell=8"))]
    out = tmp_path / "r.md"
    search_ac.experiment_report(runs, out, {"base": "ours", "not_kept": [("dwell/B", "ours:min_dwell=8")]}, "me")
    res = json.loads(out.with_suffix(".json").read_text())
    rows = {r["label"]: r for r in res["rows"]}
    assert rows["ours"]["complete"] and not rows["ours:min_dwell=8"]["complete"]
    assert rows["ours:min_dwell=8"]["runs_not_kept"] == 1 and res["chosen"]["spec"] is None
    assert "`ours:min_dwell=8` (partial)" in out.read_text()
