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


def test_keep_copies_small_files_under_results_and_restore_puts_them_back(tmp_path):
    root = tmp_path / "repo"
    (root / "results" / "jobs").mkdir(parents=True)
    for name in ("keep.sh", "restore.sh"):
        shutil.copy(ROOT / "results" / "jobs" / name, root / "results" / "jobs" / name)
    run = root / "runs" / "eval" / "x-neutral-ours-seed1"
    (run / "traces").mkdir(parents=True)
    (run / "config.json").write_text('{"a": 1}\n')
    (run / "episodes.jsonl").write_text('{"id": 0}\n{"id": 1}\n')
    (run / "summary.json").write_text("{}\n")
    (run / "traces" / "episode_00000.json").write_text("{}")
    (run / "weights.pt").write_bytes(b"\0" * 10)
    jobs = root / "results" / "jobs"
    r = subprocess.run(["bash", str(jobs / "keep.sh"), "runs/eval/x-neutral-ours-seed1"], cwd=tmp_path,
                       capture_output=True)
    assert r.returncode == 0, r.stderr
    kept = root / "results" / "runs" / "eval" / "x-neutral-ours-seed1"
    assert sorted(p.name for p in kept.iterdir()) == ["config.json", "episodes.jsonl.gz", "summary.json"]
    first = (kept / "episodes.jsonl.gz").read_bytes()
    assert subprocess.run(["bash", str(jobs / "keep.sh"), "runs/eval/x-neutral-ours-seed1"], cwd=root).returncode == 0
    assert (kept / "episodes.jsonl.gz").read_bytes() == first  # the same episodes give the same bytes
    r = subprocess.run(["bash", str(jobs / "keep.sh"), "elsewhere/x"], cwd=root, capture_output=True, text=True)
    assert r.returncode == 2 and "not under runs/" in r.stderr

    shutil.rmtree(root / "runs")  # a new machine
    (root / "runs" / "eval" / "y").mkdir(parents=True)
    r = subprocess.run(["bash", str(jobs / "restore.sh")], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0 and "1 run folders" in r.stdout
    assert (run / "episodes.jsonl").read_text() == '{"id": 0}\n{"id": 1}\n'
    assert (run / "config.json").read_text() == '{"a": 1}\n' and not (run / "weights.pt").exists()
    (run / "episodes.jsonl").write_text('{"id": 0}\n{"id": 1}\n{"id": 2}\n')  # the run went on
    assert subprocess.run(["bash", str(jobs / "restore.sh")], cwd=root, capture_output=True).returncode == 0
    assert (run / "episodes.jsonl").read_text().count("\n") == 3  # never overwritten by the kept copy
