"""python -m policy.experiment: a file's runs are run, kept, restored on a new machine, listed and reported."""

from __future__ import annotations

import gzip
import json
import shutil

import pytest

from policy import experiment as ex
from policy import run_folder as rf
from tests.cli_helpers import exit_code

FILE = """
title = "toy"
runs = "runs/toy"

[defaults]
data = "{data}"
max_steps = 3
routing = "task"
workers = 1

[[grid]]
segmenter = ["hsv", "hsv:positional=false"]
protocol = "tasks"
tasks = ["open_drawer", "turn_on_led"]
episodes = 1
name = "{{segmenter}}-{{protocol}}"

[[grid]]
segmenter = "hsv"
protocol = ["neutral"]
episodes = {{ neutral = 2 }}
name = "{{segmenter}}-{{protocol}}"

[[report]]
kind = "compare"
out = "results/toy.md"
subset = {{ tasks = 1 }}
runs = ["*-tasks"]
"""


@pytest.fixture
def project(tiny, tmp_path, monkeypatch):
    """A working directory with runs/ and results/ of its own and an experiment file on the tiny data set."""
    root, _ = tiny
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    (tmp_path / "results" / "experiments").mkdir(parents=True)
    path = tmp_path / "results" / "experiments" / "toy.toml"
    path.write_text(FILE.format(data=root))
    return path


def test_a_file_declares_its_runs_by_grid(project):
    exp = ex.load(project)
    assert [r.name for r in exp.runs] == ["hsv-tasks", "hsv_positional-false-tasks", "hsv-neutral"]
    first = exp.runs[0].cfg
    assert (first.segmenter, first.protocol, first.episodes, first.tasks) == ("hsv", "tasks", 1,
                                                                              ("open_drawer", "turn_on_led"))
    assert first.out == "runs/toy/hsv-tasks" and exp.runs[2].cfg.episodes == 2
    assert [r.name for r in exp.select(["*-tasks"])] == ["hsv-tasks", "hsv_positional-false-tasks"]
    with pytest.raises(ex.ExperimentError, match=r"no run matches 'lcbc\*'; its runs: hsv-tasks, "):
        exp.select(["lcbc*"])


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('runs = "runs/toy"', 'runs = "elsewhere"'), "'runs' must name a folder under runs/"),
    (lambda t: t.replace("max_steps = 3", "max_step = 3"), "unknown setting 'max_step'; valid: policy"),
    (lambda t: t.replace('kind = "compare"', 'kind = "plot"'), "unknown report kind 'plot'; choose one of: compare"),
    (lambda t: t.replace('runs = ["*-tasks"]', 'runs = ["oracle-*"]'), "no run matches 'oracle-*'"),
    (lambda t: t.replace("{ neutral = 2 }", "{ chains = 2 }"), "episodes gives no count for protocol 'neutral'"),
    (lambda t: t.replace('name = "{segmenter}-{protocol}"\n\n[[report]]', 'name = "hsv-tasks"\n\n[[report]]'),
     "two runs are named hsv-tasks"),
    (lambda t: t + "\n[oops]\n", "unknown key(s) oops; valid: title"),
])
def test_a_bad_file_is_a_clear_error(project, edit, message, capsys):
    project.write_text(edit(project.read_text()))
    with pytest.raises(ex.ExperimentError) as e:
        ex.load(project)
    assert message in str(e.value)
    assert exit_code(ex.main, ["status", str(project)]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.slow
def test_run_keeps_restores_lists_and_reports_from_kept_runs(project, tmp_path, capsys):
    assert ex.main(["run", str(project), "--only", "*-tasks"]) == 0
    exp = ex.load(project)
    kept = tmp_path / "results" / "runs" / "toy" / "hsv-tasks"
    assert {p.name for p in kept.iterdir()} == {"config.json", "summary.json", "summary.md", "episodes.jsonl.gz"}
    live = (tmp_path / "runs" / "toy" / "hsv-tasks" / rf.RESULT_FILE).read_bytes()
    assert gzip.decompress((kept / "episodes.jsonl.gz").read_bytes()) == live
    command = json.loads((kept / "summary.json").read_text())["command"]
    assert command.startswith("python -m policy.eval --segmenter hsv --search paper --protocol tasks")
    rows = {r["name"]: r for r in ex.status_rows(exp)}
    assert rows["hsv-tasks"]["complete"] and rows["hsv-tasks"]["kept"] == 2 and rows["hsv-neutral"]["kept"] is None
    capsys.readouterr()
    assert ex.main(["status", str(project)]) == 0
    assert "hsv-neutral" in capsys.readouterr().out
    # a new machine: the live folders are gone; run restores them from the kept copies and runs nothing again
    shutil.rmtree(tmp_path / "runs")
    assert ex.main(["run", str(project), "--only", "hsv-tasks"]) == 0
    assert (tmp_path / "runs" / "toy" / "hsv-tasks" / rf.RESULT_FILE).read_bytes() == live
    # the report reads kept runs only, and names the experiment file as what made it
    shutil.rmtree(tmp_path / "runs")
    assert ex.main(["report", str(project)]) == 0
    md = (tmp_path / "results" / "toy.md").read_text()
    assert f"Made by `python -m policy.experiment report {project.as_posix()}`" in md
    assert "| hsv | " in md and "| hsv:positional=false | " in md
    # what the check of committed reports does: the same report written elsewhere is the same text
    ex.write_reports(exp, root=tmp_path / "again")
    assert (tmp_path / "again" / "results" / "toy.md").read_text() == md


@pytest.mark.slow
def test_a_stopped_run_is_kept_and_resumes_without_duplicates(project, tmp_path, monkeypatch):
    from policy import runner

    real, seen = runner._run_one, []

    def stops_after_one(job):
        if seen:
            raise KeyboardInterrupt
        seen.append(job)
        return real(job)

    monkeypatch.setattr(runner, "_run_one", stops_after_one)
    assert ex.main(["run", str(project), "--only", "hsv-neutral"]) == 130
    kept = tmp_path / "results" / "runs" / "toy" / "hsv-neutral" / "episodes.jsonl.gz"
    assert len(gzip.decompress(kept.read_bytes()).splitlines()) == 1  # the partial run was kept at the stop
    monkeypatch.setattr(runner, "_run_one", real)
    assert ex.main(["run", str(project), "--only", "hsv-neutral"]) == 0
    ids = [r["id"] for r in rf.read_rows(tmp_path / "runs" / "toy" / "hsv-neutral" / rf.RESULT_FILE)]
    assert sorted(ids) == [0, 1]


def test_a_step_makes_what_is_missing_once_and_a_step_that_makes_nothing_is_an_error(project, tmp_path):
    text = project.read_text().replace("[defaults]", """[[step]]
name = "pack"
command = ["zipfile", "-c", "made.zip", "results/experiments/toy.toml"]
creates = "made.zip"

[defaults]""", 1)
    project.write_text(text)
    exp = ex.load(project)
    assert [s.name for s in exp.steps] == ["pack"]
    ex.run_steps(exp, [])
    made = tmp_path / "made.zip"
    stamp = made.stat().st_mtime_ns
    ex.run_steps(exp, list(exp.runs))  # present: not run again
    assert made.stat().st_mtime_ns == stamp
    project.write_text(text.replace('creates = "made.zip"', 'creates = "other.zip"'))
    with pytest.raises(ex.ExperimentError, match="step pack ended without creating other.zip"):
        ex.run_steps(ex.load(project), [])
    project.write_text(text.replace('"-c", "made.zip", "results/experiments/toy.toml"]', '"--bogus"]'))
    with pytest.raises(ex.ExperimentError, match=r"step pack failed \(exit 2\): python -m zipfile --bogus"):
        (tmp_path / "made.zip").unlink()
        ex.run_steps(ex.load(project), [])
    project.write_text(text.replace('command = ["zipfile", "-c", "made.zip", "results/experiments/toy.toml"]',
                                    'command = "zipfile -c made.zip"'))
    with pytest.raises(ex.ExperimentError, match="command must be a list of strings"):
        ex.load(project)
