"""``python -m lang.route`` and ``python -m lang.tools.report`` end to end (subprocess / in-process)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import lang.build as build
from lang import route
from lang.tools import report
from tests.lang_helpers import TINY

ROOT = Path(__file__).resolve().parents[1]
LINE = re.compile(r"^(open_drawer|turn_on_led|lift_red_block_table|unknown)\t-?\d\.\d{4}$")


def _route(args, tmp_path, stdin=None):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "SEARCH_POLICY_CACHE": str(tmp_path / "cache")}
    return subprocess.run([sys.executable, "-m", "lang.route", *args], input=stdin, capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)


@pytest.fixture
def tiny_file(tmp_path):
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(TINY))
    return path


@pytest.mark.slow
def test_route_cli_stdin_and_arguments(tiny_file, tmp_path):
    stdin = "pull the drawer open\n\nswitch on the green led\nmake me a sandwich\n"
    first = _route(["--raw", "--train", str(tiny_file)], tmp_path, stdin)
    assert first.returncode == 0, first.stderr
    lines = first.stdout.splitlines()
    assert len(lines) == 4 and all(LINE.match(x) for x in lines), lines
    assert [x.split("\t")[0] for x in lines] == ["open_drawer", "unknown", "turn_on_led", "unknown"]
    assert lines[1] == "unknown\t0.0000"  # a blank line keeps the output aligned
    assert "building the raw minilm router" in first.stderr


def test_route_cli_arguments_use_the_cached_router(tiny_file, tmp_path, capsys):
    args = ["--raw", "--train", str(tiny_file), "--cache-dir", str(tmp_path / "cache")]
    build._MEMO.clear()
    assert route.main([*args, "lift the red cube from the table", "open the drawer"]) == 0
    out, err = capsys.readouterr()
    assert [x.split("\t")[0] for x in out.splitlines()] == ["lift_red_block_table", "open_drawer"]
    assert all(LINE.match(x) for x in out.splitlines()) and "building" in err
    build._MEMO.clear()  # as a new process would: load from disk, build nothing
    assert route.main([*args, "--details", "make me a sandwich"]) == 0
    out, err = capsys.readouterr()
    task, conf, cluster_task, cluster_sim = out.strip().split("\t")
    assert task == "unknown" and cluster_task in TINY and float(conf) < 0.6 and "building" not in err
    build._MEMO.clear()


def test_route_cli_bad_encoder_is_a_clear_error(tmp_path):
    res = _route(["--encoder", str(tmp_path / "nope"), "open the drawer"], tmp_path)
    assert res.returncode == 2 and res.stdout == ""
    assert f"no folder at {tmp_path / 'nope'}" in res.stderr and "choose one of: minilm" in res.stderr


def test_report_writes_markdown_json_and_plots(tmp_path):
    build._MEMO.clear()
    train = tmp_path / "train.json"
    train.write_text(json.dumps(TINY))
    test = tmp_path / "test.json"
    test.write_text(json.dumps({"open_drawer": ["open up the drawer"], "turn_on_led": ["switch the led on"],
                                "lift_red_block_table": ["lift up the red cube"]}))
    ood = tmp_path / "ood.json"
    ood.write_text(json.dumps(["make me a sandwich", "tell me a joke"]))
    fresh = tmp_path / "fresh.json"
    fresh.write_text(json.dumps({"about": "tiny", "tasks": {
        "open_drawer": [{"text": "opne the drawre", "typos": 2}],
        "turn_on_led": [{"text": "led on please", "typos": 0}],
        "lift_red_block_table": [{"text": "pick up the red cube", "typos": 0}]}}))
    test2 = tmp_path / "dev_independent.json"
    test2.write_text(json.dumps({"open_drawer": ["could you open the drawer"], "turn_on_led": ["light up the led"],
                                 "lift_red_block_table": ["raise the red cube"]}))
    held = tmp_path / "ood_heldout.json"
    held.write_text(json.dumps([{"text": "defrost the freezer in the garage", "kind": "household"},
                                {"text": "which planet has the most moons", "kind": "question"}]))
    out = tmp_path / "out"
    assert report.main(["--variants", "raw", "--train", str(train), "--test", str(test), "--ood", str(ood),
                        "--dev", str(test2), "--fresh", str(fresh), "--ood-heldout", str(held),
                        "--out", str(out), "--cache-dir", str(tmp_path / "cache")]) == 0
    data = json.loads((out / "clustering.json").read_text())
    (row,) = data["rows"]
    assert row["name"] == "minilm raw" and row["train"]["n"] == 12 and row["test"]["n"] == 3
    assert row["train"]["ari"] == 1.0 and row["test"]["routing_accuracy"] == 1.0 and row["ood"]["rejected"] == 1.0
    assert 0 < row["train"]["silhouette"] <= 1
    sets = row["test_sets"]
    assert set(sets) == {"test.json", "dev_independent.json"} and sets["dev_independent.json"]["n"] == 3
    assert sets["test.json"]["accuracy"] == 1.0 and sets["test.json"]["lifts"] == [1, 1]
    lo, hi = sets["test.json"]["ci95"]
    assert 0.4 < lo < 1.0 and hi == 1.0
    gate = row["gate"]
    assert gate["false_reject"]["n"] == 9 and gate["false_accept"]["n"] == 4  # three sets; probes + held-out
    fr = row["fresh"]
    assert (fr["all"]["n"], fr["clean"]["n"], fr["with typos"]["n"]) == (3, 2, 1)
    typed = row["mistyped"]["test.json"]
    assert set(typed["per_errors"]) == {"1", "2", "3"} and len(typed["cells"]) == 18
    assert all(c["n"] == 3 and 0 <= c["accuracy"] <= 1 for c in typed["cells"].values())
    assert row["routing_time"]["p50_ms"] > 0 and row["spelling"]["split_joined"] is True
    assert set(gate["false_accept"]["per_kind"]) == {"household", "question", "probe (ood.json)"}
    md = (out / "clustering.md").read_text()
    assert "Command: `python -m lang.tools.report --variants raw" in md and "| minilm raw |" in md and "0.943" in md
    assert "## Both earlier test sets" in md and "| minilm raw | dev_independent.json | 3 |" in md
    assert "## Mistyped instructions" in md and "| swap |" in md and "## The fresh held-out set" in md
    assert "## Routing time" in md
    assert "## The gate on held-out sentences" in md
    assert (out / "pca_minilm_raw.png").stat().st_size > 10_000
    build._MEMO.clear()


@pytest.mark.slow
def test_route_cli_answers_every_line_when_one_is_not_utf8(tiny_file, tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "SEARCH_POLICY_CACHE": str(tmp_path / "cache")}
    stdin = b"pull the drawer open\n\xff\xfe\xc3(bad bytes\nswitch on the green led\n"
    proc = subprocess.run([sys.executable, "-m", "lang.route", "--raw", "--train", str(tiny_file)], input=stdin,
                          capture_output=True, cwd=ROOT, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr.decode()
    lines = proc.stdout.decode().splitlines()
    assert [x.split("\t")[0] for x in lines] == ["open_drawer", "unknown", "turn_on_led"]
    assert lines[1] == "unknown\t0.0000"
    err = proc.stderr.decode()
    assert "error: line 2 is not UTF-8 text; answered unknown" in err and "Traceback" not in err


def test_route_cli_arguments_with_undecodable_bytes_are_answered_unknown(tiny_file, tmp_path, capsys):
    args = ["--raw", "--train", str(tiny_file), "--cache-dir", str(tmp_path / "cache")]
    build._MEMO.clear()
    assert route.main([*args, "open the drawer", "bad \udcff bytes"]) == 0
    out, err = capsys.readouterr()
    assert [x.split("\t")[0] for x in out.splitlines()] == ["open_drawer", "unknown"]
    assert "argument 2 is not UTF-8 text" in err
    build._MEMO.clear()
