"""policy.tools.report: the comparison table, the README block between markers, charts, bad input."""

from __future__ import annotations

import json

from policy.tools import report
from tests.cli_helpers import exit_code


def _run(tmp_path, name, protocol, rate, **extra):
    d = tmp_path / name
    d.mkdir()
    s = {"segmenter": "hsv", "segmenter_label": "hsv", "protocol": protocol, "search": "paper", "episodes": 10,
         "success_rate": rate, "success_ci95": [rate - 0.1, rate + 0.1], "per_task": {"open_drawer": rate},
         "steps_per_second": 30.0, "command": f"python -m policy.eval --protocol {protocol}", "seed": 0, "scene": "D",
         **extra}
    (d / "summary.json").write_text(json.dumps(s))
    return d


def test_report_writes_table_charts_and_readme_block(tmp_path):
    a = _run(tmp_path, "a", "tasks", 0.5)
    b = _run(tmp_path, "b", "chains", 0.4, rates=[0.4, 0.2, 0.1, 0.0, 0.0], avg_len=0.7, complete=False,
             planned_episodes=1000)
    readme = tmp_path / "README.md"
    readme.write_text(f"# Results\n\nintro\n\n{report.BEGIN}\nold table\n{report.END}\n\nafter\n")
    assert report.main([str(a), str(b), "--out", str(tmp_path / "out"), "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert "old table" not in text and text.startswith("# Results\n\nintro") and text.rstrip().endswith("after")
    assert "| tasks | D | 0 (development) | hsv | paper | 10 | 50.0 (40.0-60.0) | - |" in text
    assert "10 of 1000 (partial)" in text
    # published CALVIN figures stand apart, under a heading that says they are not comparable
    head, published = text.split("### Published CALVIN figures (not comparable)")
    assert "61.4" not in head and "HULC" not in head and "above" not in text
    assert "| tasks | 61.4 % |" in published and "| HULC |" in published and "not comparable" in published
    assert (tmp_path / "out" / "per_task_tasks.png").stat().st_size > 0
    assert (tmp_path / "out" / "summaries" / "a.json").is_file()
    # a second report replaces the block again, once
    assert report.main([str(a), "--out", str(tmp_path / "out"), "--readme", str(readme)]) == 0
    assert readme.read_text().count(report.BEGIN) == 1 and "partial" not in readme.read_text()
    # a copied summary file serves as a run: the report can be remade from results/policy/summaries
    copied = tmp_path / "out" / "summaries" / "a.json"
    assert report.main([str(copied), "--out", str(tmp_path / "out")]) == 0
    assert "| tasks | D | 0 (development) |" in (tmp_path / "out" / "comparison.md").read_text()


def test_a_run_without_summary_is_a_clear_error(tmp_path, capsys):
    (tmp_path / "unfinished").mkdir()
    assert exit_code(report.main, [str(tmp_path / "unfinished"), "--out", str(tmp_path / "o")]) == 2
    assert "has no summary.json" in capsys.readouterr().err


def test_two_learned_candidates_get_their_own_rows_and_summary_files(tmp_path):
    """Two LCBC candidates' runs share a folder name (C-tasks) and the label ``lcbc (ensemble)``: their rows name
    the weights, and their copied summaries do not overwrite each other."""
    runs = []
    for name, rate in (("gmm5", 0.2), ("default", 0.1)):
        (tmp_path / name).mkdir()
        runs.append(_run(tmp_path / name, "C-tasks", "tasks", rate, policy="lcbc", segmenter="none",
                         segmenter_label="lcbc (ensemble)", search="none", scene="C",
                         command=f"python -m policy.eval --policy lcbc --weights runs/{name}/foldC/weights.pt"))
    out = tmp_path / "out"
    assert report.main([*map(str, runs), "--out", str(out)]) == 0
    text = (out / "comparison.md").read_text()
    assert text.startswith("# Evaluation runs")
    assert "| lcbc (ensemble), weights gmm5/foldC | none | 10 | 20.0" in text
    assert "| lcbc (ensemble), weights default/foldC | none | 10 | 10.0" in text
    assert json.loads((out / "summaries" / "gmm5-C-tasks.json").read_text())["success_rate"] == 0.2
    assert json.loads((out / "summaries" / "default-C-tasks.json").read_text())["success_rate"] == 0.1
