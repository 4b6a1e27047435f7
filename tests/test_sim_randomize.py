"""Domain randomisation of training renders (sim.randomize): data, validated, seeded, apart from the shifts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.randomize import list_randomizations, load_randomization


def test_built_ins_load_and_draw_the_same_shift_from_the_same_seed():
    from sim.scene_spec import load_scene

    assert {"none", "photometric", "scene", "all"} <= set(list_randomizations())
    assert load_randomization("none") is None and load_randomization(None) is None
    r = load_randomization("all")
    scene = load_scene("A")
    a = [r.sample(np.random.default_rng([3, i]), scene) for i in range(20)]
    b = [r.sample(np.random.default_rng([3, i]), scene) for i in range(20)]
    assert [x.settings for x in a] == [x.settings for x in b]
    drawn = {k for x in a for k in x.settings}
    assert {"light", "white_balance", "noise_std", "camera", "textures", "distractors"} <= drawn
    (lo_x, hi_x), (lo_y, hi_y) = scene.table_box
    for x in a:
        for d in x.settings.get("distractors", []):
            px, py = d["position"]
            assert not (lo_x - 0.06 <= px <= hi_x + 0.06 and lo_y - 0.06 <= py <= hi_y + 0.06)
    photometric = load_randomization("photometric")
    keys = {k for i in range(20) for k in photometric.sample(np.random.default_rng(i)).settings}
    assert not keys & {"camera", "textures", "distractors"}


def test_sampling_never_reads_a_shift_file(monkeypatch):
    import sim.shift_spec as ss

    def nope(*a, **k):
        raise AssertionError("a shift file was read")

    monkeypatch.setattr(ss, "_find", nope)
    monkeypatch.setattr(ss, "load_shift", nope)
    r = load_randomization("all")
    for i in range(10):
        r.sample(np.random.default_rng(i))


@pytest.mark.parametrize("families, message", [
    ({"fog": {"p": 1}}, "unknown family 'fog'; choose from light"),
    ({"noise": {"p": 1, "sigma": [1, 2]}}, "noise: unknown key(s) sigma; valid: p, std"),
    ({"noise": {"p": 1.5, "std": [1, 2]}}, "noise.p: expected a number in [0, 1]"),
    ({"gain": {"p": 1, "range": [2, 1]}}, "gain.range: expected [low, high] with low <= high"),
    ({"jpeg": {"p": 1}}, "jpeg: needs 'quality'"),
    ({}, "at least one of light"),
])
def test_bad_files_name_the_key_and_the_choices(families, message, tmp_path):
    path = tmp_path / "mine.json"
    path.write_text(json.dumps({"name": "mine", "families": families}))
    with pytest.raises(ValueError) as e:
        load_randomization(str(path))
    assert message in str(e.value)
    with pytest.raises(ValueError, match="unknown randomisation 'fogg'; choose one of: all, all_unseen, none, "):
        load_randomization("fogg")


def test_randomised_renders_are_seeded_and_differ_from_clean_ones(tmp_path, monkeypatch):
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path))
    from segmenters.tools.renders import load_renders, make_renders

    clean = make_renders("A", 3, 5)
    a = load_renders(["A"], 3, 5, randomize="all")
    b = make_renders("A", 3, 5, randomize="all")
    assert a.digest() == b.digest() != clean.digest()
    assert (a.scene_obs == clean.scene_obs).all()  # the same states, other looks
    assert load_renders(["A"], 3, 5, randomize="all").digest() == a.digest()  # from the cache
    with pytest.raises(ValueError, match="a shift \\(evaluation\\) or a randomisation"):
        make_renders("A", 1, 5, shift="noise", randomize="all")
