"""Every report an experiment file makes is rewritten from the kept runs and must equal the committed one.

Reads committed files only (results/experiments/*.toml, results/runs/..., the reports): no data set, no
simulator, so it is fast. A report that differs was edited by hand or made from runs that were not kept;
remake it with ``python -m policy.experiment report FILE`` from kept runs.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / "results" / "experiments").glob("*.toml"))


def test_there_are_experiment_files():
    assert FILES, "results/experiments/ holds no experiment file"


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_committed_reports_follow_from_the_kept_runs(path, tmp_path, monkeypatch):
    from policy import experiment as ex

    monkeypatch.chdir(ROOT)  # the file's paths are the repository's
    exp = ex.load(path.relative_to(ROOT))
    written = ex.write_reports(exp, root=tmp_path)
    outs = {w.relative_to(tmp_path) for w in written}
    for rep in exp.reports:  # a report none of whose runs is kept yet (a planned experiment) is not committed
        if rep.out not in outs:
            kept = [r for r in exp.select(rep.options.get("runs")) if (exp.kept(r) / "config.json").is_file()]
            assert not kept, f"{rep.out}: its kept runs wrote no report"
            assert not (ROOT / rep.out).exists(), f"{rep.out} is committed but none of its runs is kept"
    for rep in exp.reports:
        if rep.options.get("readme"):  # the README block it writes is the one committed
            marker = ex.readme_marker(rep)
            readme = rep.options["readme"]
            assert _block(tmp_path / readme, marker) == _block(ROOT / readme, marker), (
                f"the block {marker!r} of {readme} does not follow from the kept runs of {path.name}")
    for rel in sorted(outs):
        committed, fresh = ROOT / rel, tmp_path / rel
        assert committed.is_file(), f"{rel} is not committed"
        assert fresh.read_text() == committed.read_text(), (
            f"{rel} does not follow from the kept runs of {path.name}; remake it with "
            f"python -m policy.experiment report {path.relative_to(ROOT)}")


def _block(path: Path, marker: str) -> str:
    text = path.read_text()
    begin, end = f"<!-- {marker}: begin -->", f"<!-- {marker}: end -->"
    assert begin in text and end in text, f"{path} has no block {marker!r}"
    return text[text.index(begin):text.index(end)]


def test_the_published_figures_in_the_results_index_are_the_report_tools():
    """results/README.md quotes the paper's and CALVIN baselines' published figures from policy.tools.report."""
    from policy.tools.report import published

    block = _block(ROOT / "results" / "README.md", "policy.tools.report published")
    assert block.split("-->", 1)[1].strip() == "\n".join(published(("tasks", "neutral", "chains"))).strip()


def test_the_preset_sweep_follows_from_its_kept_outcomes(tmp_path):
    """results/validation.md's sweep section is redrawn from validation.json's per-episode outcomes alone."""
    import shutil

    from policy.tools import sweep

    md = tmp_path / "validation.md"
    shutil.copy(ROOT / "results" / "validation.md", md)
    shutil.copy(ROOT / "results" / "validation.json", tmp_path / "validation.json")
    sweep.redraw(md)
    marker = "policy.tools.sweep"
    assert _block(md, marker) == _block(ROOT / "results" / "validation.md", marker), (
        "results/validation.md's sweep section does not follow from results/validation.json")
    assert (tmp_path / "validation.json").read_text() == (ROOT / "results" / "validation.json").read_text()


def test_archived_reports_are_marked_and_cited_by_nothing_current():
    archive = ROOT / "results" / "archive"
    reports = sorted(p for p in archive.glob("*.md") if p.name != "README.md")
    index = (archive / "README.md").read_text()
    for p in reports:
        assert "**Archived: not regenerable.**" in p.read_text(), f"{p.name} does not say it is archived"
        assert f"]({p.name})" in index, f"results/archive/README.md does not list {p.name}"


def test_redraw_without_its_json_is_a_clear_error(tmp_path, capsys):
    from policy.tools import sweep

    with pytest.raises(SystemExit) as e:
        sweep.main(["--redraw", "--out", str(tmp_path / "v.md")])
    assert e.value.code == 2 and f"--redraw: {tmp_path / 'v.json'} does not exist" in capsys.readouterr().err
