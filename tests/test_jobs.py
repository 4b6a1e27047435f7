"""results/jobs: the long jobs' scripts parse, and keep.sh copies a run's small files and nothing else."""

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
JOBS = sorted((ROOT / "results" / "jobs").glob("*.sh"))


@pytest.mark.parametrize("script", JOBS, ids=[p.name for p in JOBS])
def test_job_scripts_parse(script):
    assert subprocess.run(["bash", "-n", str(script)], capture_output=True).returncode == 0


def test_keep_copies_small_files_under_results(tmp_path):
    root = tmp_path / "repo"
    (root / "results" / "jobs").mkdir(parents=True)
    shutil.copy(ROOT / "results" / "jobs" / "keep.sh", root / "results" / "jobs" / "keep.sh")
    run = root / "runs" / "eval" / "x-neutral-ours-seed1"
    (run / "traces").mkdir(parents=True)
    (run / "config.json").write_text('{"a": 1}\n')
    (run / "episodes.jsonl").write_text('{"id": 0}\n{"id": 1}\n')
    (run / "summary.json").write_text("{}\n")
    (run / "traces" / "episode_00000.json").write_text("{}")
    (run / "weights.pt").write_bytes(b"\0" * 10)
    keep = root / "results" / "jobs" / "keep.sh"
    r = subprocess.run(["bash", str(keep), "runs/eval/x-neutral-ours-seed1"], cwd=tmp_path, capture_output=True)
    assert r.returncode == 0, r.stderr
    kept = root / "results" / "runs" / "eval" / "x-neutral-ours-seed1"
    assert sorted(p.name for p in kept.iterdir()) == ["config.json", "episodes.jsonl", "summary.json"]
    assert (kept / "episodes.jsonl").read_text() == '{"id": 0}\n{"id": 1}\n'
    r = subprocess.run(["bash", str(keep), "elsewhere/x"], cwd=root, capture_output=True, text=True)
    assert r.returncode == 2 and "not under runs/" in r.stderr
