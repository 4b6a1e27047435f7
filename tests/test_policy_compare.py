"""policy.tools.compare: the shared subset of runs of different sizes, the agreement checks, the report."""

from __future__ import annotations

import json

import pytest

from policy.tools.compare import compare, main, parse_subset, subset_ids, summarize_subset
from tests.cli_helpers import exit_code


def _run(folder, segmenter, protocol, n, rows, tasks=None, seed=0):
    folder.mkdir(parents=True)
    cfg = {"segmenter": segmenter, "protocol": protocol, "episodes_arg": n, "tasks": tasks, "max_steps": 360,
           "search": "ours", "seed": seed, "routing": "router", "data": "/data"}
    (folder / "config.json").write_text(json.dumps(cfg))
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows) + '{"id": 9')  # cut line
    return folder


def _row(i, success, completed=None):
    return {"id": i, "success": success, "completed": int(success) if completed is None else completed}


def test_tasks_subset_takes_the_same_rollouts_of_runs_of_any_size(tmp_path):
    tasks = ["open_drawer", "close_drawer"]
    # big run: 5 per task (ids 0-4 task 0, 5-9 task 1); small run: 2 per task (ids 0-1, 2-3)
    big = _run(tmp_path / "big", "hsv", "tasks", 5, [_row(i, i in (0, 5, 6, 3)) for i in range(10)], tasks)
    small = _run(tmp_path / "small", "fastsam", "tasks", 2, [_row(0, True), _row(1, False), _row(2, False)], tasks)
    ids, planned = subset_ids(json.loads((big / "config.json").read_text()), 2)
    assert ids == {0, 1, 5, 6} and planned == 4
    out = {s["segmenter"]: s for s in compare([big, small], {"tasks": 2})}
    assert out["hsv"]["episodes"] == 4 and out["hsv"]["success_rate"] == 0.75 and out["hsv"]["complete"]
    assert out["fastsam"]["episodes"] == 3 and not out["fastsam"]["complete"]  # id 3 not run yet
    assert out["fastsam"]["success_rate"] == pytest.approx(1 / 3)
    lo, hi = out["hsv"]["success_ci95"]
    assert lo < 0.75 < hi
    from policy.tools.compare import table

    # the header counts the runs' own tasks (a --tasks subset: 2 tasks x 2), not all 34
    assert "tasks: success (2 per task, 4 rollouts)" in table(list(out.values()), {"tasks": 2})


def test_chains_average_length_is_the_mean_completed(tmp_path):
    rows = [_row(i, c > 0, c) for i, c in enumerate([0, 1, 2, 5, 3, 3, 0, 0])]
    run = _run(tmp_path / "c", "hsv", "chains", 8, rows)
    cfg = json.loads((run / "config.json").read_text())
    s = summarize_subset(cfg, rows, 4)
    assert s["avg_len"] == pytest.approx(2.0) and s["rates"] == [0.75, 0.5, 0.25, 0.25, 0.25]
    assert s["avg_len_ci95"][0] < 2.0 < s["avg_len_ci95"][1]
    with pytest.raises(ValueError, match="8 chains, fewer than the subset's 20"):
        summarize_subset(cfg, rows, 20)


def test_runs_that_disagree_or_are_not_runs_are_refused(tmp_path):
    a = _run(tmp_path / "a", "hsv", "neutral", 10, [_row(0, True)])
    b = _run(tmp_path / "b", "oracle", "neutral", 10, [_row(0, True)], seed=1)
    with pytest.raises(ValueError, match=r"neutral runs disagree on seed: .* has 0, .* has 1"):
        compare([a, b], {"neutral": 5})
    with pytest.raises(ValueError, match="protocol 'neutral' is not in --subset"):
        compare([a], {"tasks": 3})
    c = _run(tmp_path / "c", "oracle", "neutral", 10, [_row(0, True)])
    cfg = json.loads((c / "config.json").read_text())
    (c / "config.json").write_text(json.dumps({**cfg, "env": "calvin"}))
    with pytest.raises(ValueError, match=r"disagree on env: .* has 'calvin-like', .* has 'calvin'.*not paired"):
        compare([a, c], {"neutral": 5})
    (c / "config.json").write_text(json.dumps({**cfg, "env": "calvin-like", "scene": "D"}))
    assert len(compare([a, c], {"neutral": 5})) == 2  # a config without the keys means the look-alike's D
    # runs made on two builds of the data set (other frames) are not the same episodes
    d = _run(tmp_path / "d", "oracle", "neutral", 10, [_row(0, True)])
    e = _run(tmp_path / "e", "hsv", "neutral", 10, [_row(0, True)])
    for f, digest in ((d, "1"), (e, "2")):
        cfg = json.loads((f / "config.json").read_text())
        (f / "config.json").write_text(json.dumps({**cfg, "data_identity": {"training": {"manifest": digest}}}))
    with pytest.raises(ValueError, match=r"neutral runs were made on different data: .*d and .*e"):
        compare([d, e], {"neutral": 5})
    with pytest.raises(ValueError, match=r"a does not record which data set it ran on \(.*d does\)"):
        compare([a, d], {"neutral": 5})
    with pytest.raises(ValueError, match="is not a policy.eval run folder"):
        compare([tmp_path], {"neutral": 3})
    with pytest.raises(ValueError, match="unknown protocol 'neutrl'; choose from tasks, neutral, chains"):
        parse_subset("neutrl=3")
    with pytest.raises(ValueError, match="needs a count >= 1"):
        parse_subset("tasks=0")
    assert parse_subset("tasks=3, chains=100") == {"tasks": 3, "chains": 100}


def test_main_writes_table_chart_and_readme_block(tmp_path):
    runs = [_run(tmp_path / "h", "hsv", "neutral", 4, [_row(i, i != 2) for i in range(4)]),
            _run(tmp_path / "o", "oracle", "neutral", 4, [_row(i, True) for i in range(4)]),
            _run(tmp_path / "hc", "hsv", "chains", 4, [_row(i, True, 2) for i in range(4)])]
    readme = tmp_path / "README.md"
    readme.write_text("# Results\n")
    out = tmp_path / "res" / "segmenters.md"
    assert main([str(r) for r in runs] + ["--subset", "neutral=4,chains=4", "--out", str(out),
                                          "--readme", str(readme)]) == 0
    text = out.read_text()
    assert "| hsv | 75.0 % [" in text and "| oracle | 100.0 % [" in text and "2.00 [2.00, 2.00]" in text
    assert out.with_suffix(".png").stat().st_size > 1000 and json.loads(out.with_suffix(".json").read_text())
    assert ("<!-- policy.tools.compare: begin -->" in readme.read_text()
            and "side by side on the shared subset](res/segmenters.png)" in readme.read_text())
    assert exit_code(main, [str(runs[0]), "--subset", "tasks=x"]) == 2
    # without chains in the subset, neither the caption nor the table speak of chains
    assert main([str(r) for r in runs[:2]] + ["--subset", "neutral=4", "--out", str(out)]) == 0
    text = out.read_text()
    assert "the first 4 neutral episodes (search" in text and "chains" not in text
    assert "| hsv | 75.0 % [" in text and "\n|---|---|\n| hsv" in text


def test_label_names_a_row_and_two_runs_under_one_name_are_refused(tmp_path):
    old = _run(tmp_path / "old", "fastsam", "neutral", 4, [_row(i, i == 0) for i in range(4)])
    new = _run(tmp_path / "new", "fastsam", "neutral", 4, [_row(i, i < 3) for i in range(4)])
    with pytest.raises(ValueError,
                       match=r"two neutral runs named 'fastsam': .*old and .*new; name one with LABEL=FOLDER"):
        compare([old, new], {"neutral": 4})
    out = compare([f"fastsam (first weights)={old}", str(new)], {"neutral": 4})
    assert [(s["segmenter"], s["spec"], s["success_rate"]) for s in out] == [
        ("fastsam", "fastsam", 0.75), ("fastsam (first weights)", "fastsam", 0.25)]
    with pytest.raises(ValueError, match="an empty label"):
        compare([f"={old}"], {"neutral": 4})
    md = tmp_path / "s.md"
    assert main([f"fastsam (first weights)={old}", str(new), "--subset", "neutral=4", "--out", str(md)]) == 0
    text = md.read_text()
    assert "| fastsam (first weights) | 25.0 % [" in text and "| fastsam | 75.0 % [" in text
    assert f"'fastsam (first weights)={old}'" in text  # the command quotes the label: copy-pasteable


def test_paired_tests_on_shared_episodes_with_holm_and_bootstrap(tmp_path):
    from policy.stats import mcnemar
    from policy.tools.compare import pairs_table, paired_tests

    tasks = ["open_drawer", "close_drawer"]

    def row(i, ok, c=None):
        return {**_row(i, ok, c), "tasks": [tasks[i // 20]]}

    # 40 rollouts (20 per task): hsv wins 30, oracle all 40, fastsam equals hsv; ids 0-19 open_drawer
    hsv = _run(tmp_path / "h", "hsv", "tasks", 20, [row(i, i % 4 != 0) for i in range(40)], tasks)
    ora = _run(tmp_path / "o", "oracle", "tasks", 20, [row(i, True) for i in range(40)], tasks)
    fsm = _run(tmp_path / "f", "fastsam", "tasks", 20, [row(i, i % 4 != 0) for i in range(40)], tasks)
    pairs = {(p["a"], p["b"]): p for p in paired_tests(compare([hsv, ora, fsm], {"tasks": 20}))}
    assert set(pairs) == {("hsv", "fastsam"), ("hsv", "oracle"), ("fastsam", "oracle")}
    ho = pairs[("hsv", "oracle")]
    assert (ho["paired"], ho["only_a"], ho["only_b"]) == (40, 0, 10) and ho["diff"] == pytest.approx(0.25)
    assert (ho["p"] == pytest.approx(mcnemar([True] * 30 + [False] * 10, [True] * 40)["p"])
            == pytest.approx(2 * 0.5 ** 10))
    # Holm over three pairs: the smallest p times 3, the ties with no discordant pair stay at 1
    assert ho["p_holm"] == pytest.approx(min(1.0, 3 * ho["p"])) and ho["significant"]
    assert pairs[("hsv", "fastsam")]["p"] == 1.0 and not pairs[("hsv", "fastsam")]["significant"]
    assert [g["task"] for g in ho["tasks"]] == ["open_drawer", "close_drawer"] and ho["tasks"][0]["n"] == 20

    # chains: oracle completes one more task than hsv on every shared chain
    ch = [_run(tmp_path / "hc", "hsv", "chains", 30, [row(i % 20, True, 1 + i % 3) for i in range(30)]),
          _run(tmp_path / "oc", "oracle", "chains", 30, [row(i % 20, True, 2 + i % 3) for i in range(30)])]
    for r in ch:  # ids must be unique per run: rewrite them 0..29
        lines = [json.loads(x) for x in (r / "episodes.jsonl").read_text().splitlines()[:-1]]
        (r / "episodes.jsonl").write_text("".join(json.dumps({**x, "id": k}) + "\n" for k, x in enumerate(lines)))
    (pc,) = paired_tests(compare(ch, {"chains": 30}))
    assert pc["avg_len_diff"] == pytest.approx(1.0) and pc["avg_len_ci"] == [pytest.approx(1.0), pytest.approx(1.0)]
    assert pc["avg_len_significant"] and pc["avg_len_confidence"] == pytest.approx(0.95)
    text = pairs_table(list(pairs.values()) + [pc])
    assert "| tasks | hsv vs oracle | 40 | 0 / 10 | +25.0 points |" in text and "| hsv vs oracle | 30 | +1.00 |" in text
    assert "open_drawer 15/20 of 20" in text


def test_a_learned_policy_sits_beside_the_search_policy_whose_runs_still_agree_on_their_search(tmp_path):
    a = _run(tmp_path / "a", "hsv", "neutral", 10, [_row(0, True), _row(1, True)])
    lcbc = _run(tmp_path / "l", "none", "neutral", 10, [_row(0, False), _row(1, True)])
    cfg = json.loads((lcbc / "config.json").read_text())
    (lcbc / "config.json").write_text(json.dumps({**cfg, "policy": "lcbc", "search": "none"}))
    out = {s["segmenter"]: s for s in compare([a, lcbc], {"neutral": 2})}
    assert out["lcbc"]["success_rate"] == 0.5 and out["hsv"]["success_rate"] == 1.0
    from policy.tools.compare import searched, table

    # the rows are runs, not segmenters, and the learned one's lack of a search is said, not printed as `none`
    rows = list(out.values())
    assert table(rows, {"neutral": 2}).startswith("| run |")
    assert searched(rows) == "search `ours`; the learned policy searches nothing"
    assert table([out["hsv"]], {"neutral": 2}).startswith("| segmenter |")
    b = _run(tmp_path / "b", "oracle", "neutral", 10, [_row(0, True)])
    cfg = json.loads((b / "config.json").read_text())
    (b / "config.json").write_text(json.dumps({**cfg, "search": "paper"}))
    with pytest.raises(ValueError, match="neutral runs disagree on search"):
        compare([a, lcbc, b], {"neutral": 2})


def test_a_run_is_named_by_the_search_values_it_recorded():
    from policy.config import PRESETS, search_label

    dev = PRESETS["ours_dev"].as_dict()
    assert search_label("ours", PRESETS["ours"].as_dict()) == "ours"
    assert search_label("ours", dev) == "ours_dev"  # a run of `ours` before the validated values
    assert search_label("ours:alpha=0.8", {**dev, "alpha": 0.8}) == "ours_dev:alpha=0.8"
    assert search_label("ours", {**dev, "alpha": 0.5}) == "ours (earlier values)"
    older = {k: v for k, v in PRESETS["paper"].as_dict().items() if k != "give_up"}  # predates a field
    assert search_label("paper", older) == "paper" and search_label("paper", None) == "paper"


def test_runs_of_one_preset_name_with_other_values_are_not_paired(tmp_path):
    from policy.config import PRESETS

    a = _run(tmp_path / "a", "hsv", "neutral", 2, [_row(0, True), _row(1, False)])
    b = _run(tmp_path / "b", "oracle", "neutral", 2, [_row(0, True), _row(1, True)])
    for folder, preset in ((a, "ours_dev"), (b, "ours")):
        cfg = json.loads((folder / "config.json").read_text())
        (folder / "config.json").write_text(json.dumps({**cfg, "search_config": PRESETS[preset].as_dict()}))
    with pytest.raises(ValueError, match="disagree on search.*'ours_dev'.*'ours'"):
        compare([a, b], {"neutral": 2})


def test_task_gaps_rank_by_discordant_successes_then_share():
    from policy.tools.compare import _task_gaps

    # outcomes: id -> (success, length, first task); open_drawer: 9 of 10 apart; close_drawer: 1 of 1
    oa = ({i: (True, 1, "open_drawer") for i in range(10)}
          | {10: (True, 1, "close_drawer"), 11: (True, 1, "turn_on_led")})
    ob = ({i: (i == 0, 1, "open_drawer") for i in range(10)}
          | {10: (False, 1, "close_drawer"), 11: (True, 1, "turn_on_led")})
    gaps = _task_gaps(sorted(oa), oa, ob)
    assert [(g["task"], g["n"], g["a"], g["b"]) for g in gaps] == [("open_drawer", 10, 10, 1),
                                                                    ("close_drawer", 1, 1, 0)]
