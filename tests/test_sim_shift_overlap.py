"""Issue 59's protocol: training randomisations keep the evaluation shifts' values out of their ranges."""

from __future__ import annotations

import pytest

from sim.randomize import NONE, list_randomizations, load_randomization
from sim.shift_overlap import main, overlaps, shift_overlaps

NAMES = [n for n in list_randomizations() if n != NONE]


@pytest.mark.parametrize("name", NAMES)
def test_a_randomisation_keeps_every_evaluation_value_out_or_says_why(name):
    r = load_randomization(name)
    found = overlaps(r)
    if r.overlaps_evaluation:
        assert found, f"{name} says it overlaps the evaluation shifts but none of their values is in its ranges"
    else:
        assert not found, f"{name}: evaluation-shift values inside its ranges: {found[:5]}"


def test_there_are_unseen_randomisations_for_every_kind():
    for name in ("photometric_unseen", "scene_unseen", "all_unseen"):
        r = load_randomization(name)
        assert r.overlaps_evaluation is None and not overlaps(r)
    assert set(load_randomization("all_unseen").families) == (
        set(load_randomization("photometric_unseen").families) | set(load_randomization("scene_unseen").families))


def test_what_counts_as_inside():
    fams = {"noise": {"p": 0.5, "std": [1, 5]}, "white_balance": {"p": 0.5, "range": [0.9, 1.05]},
            "camera": {"p": 1, "eye": 0.02, "target": 0.0, "roll": 1}, "light": {"p": 0.0, "ambient": [0.2, 0.9]}}
    assert shift_overlaps(fams, {"noise_std": 6}) == []
    assert shift_overlaps(fams, {"noise_std": 5}) == ["noise std 5 inside std [1, 5]"]  # the ends are inside
    assert shift_overlaps(fams, {"white_balance": [1.0, 1.0, 0.95]}) == [
        "white balance channel 2 0.95 inside range [0.9, 1.05]"]  # a channel of 1 changes nothing: not a value
    cam = {"camera": {"eye": [0.01, 0.0, 0.05], "roll": 2}}
    assert shift_overlaps(fams, cam) == ["camera eye[0] 0.01 inside +-0.02"]
    assert shift_overlaps(fams, {"light": {"ambient": 0.5}}) == []  # a family drawn with p 0 is left out
    assert shift_overlaps({"jpeg": {"p": 0.3, "quality": [8, 90]}}, {"jpeg_quality": 12}) == [
        "jpeg quality 12 inside quality [8, 90]"]


def test_the_cli_lists_and_fails_on_an_unexplained_overlap(tmp_path, capsys):
    assert main(["photometric_unseen"]) == 0
    assert main(["photometric"]) == 0  # overlaps, and says why
    assert "noise:2: noise std 16 inside std [1, 22]" in capsys.readouterr().out
    bad = tmp_path / "bad.json"
    bad.write_text('{"name": "bad", "description": "x", "families": {"noise": {"p": 0.5, "std": [1, 22]}}}')
    assert main([str(bad)]) == 1
