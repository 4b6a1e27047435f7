"""Scene D stays unseen: every tool that tunes, trains or chooses refuses it by the loaded scene's name."""

from __future__ import annotations

import pytest

from sim.scene_spec import training_scenes
from sim.scene_spec import BUILTIN_DIR
from tests.cli_helpers import exit_code


@pytest.fixture
def d_copy(tmp_path):
    """Scene D under another file name: only its name inside says which scene it is."""
    path = tmp_path / "my_table.json"
    path.write_text((BUILTIN_DIR / "D.json").read_text())
    return path


def test_training_scenes_are_loaded_and_held_out_ones_refused(tmp_path, d_copy):
    assert training_scenes("a, B") == ["A", "B"] and training_scenes(["C"]) == ["C"]
    a_copy = tmp_path / "a_copy.json"
    a_copy.write_text((BUILTIN_DIR / "A.json").read_text())
    assert training_scenes(str(a_copy)) == [str(a_copy)]  # a training scene by path is fine
    with pytest.raises(ValueError, match="scene D is held out; use A, B, C"):
        training_scenes("A,D")
    with pytest.raises(ValueError, match=r"my_table.json' \(scene D, by its name\) is held out"):
        training_scenes(f"A,{d_copy}")
    with pytest.raises(ValueError, match="unknown scene 'E'.*use A, B, C"):
        training_scenes("E")
    with pytest.raises(ValueError, match="no scenes given"):
        training_scenes(" , ")


def test_hsv_fit_refuses_scene_d_by_path(d_copy, capsys):
    from segmenters.tools import hsv_fit

    assert exit_code(hsv_fit.main, ["--scenes", str(d_copy)]) == 2
    assert "(scene D, by its name) is held out" in capsys.readouterr().err


def test_fastsam_train_refuses_scene_d_by_path(d_copy, tmp_path):
    from segmenters.tools.fastsam_train import main

    with pytest.raises(ValueError, match=r"\(scene D, by its name\) is held out"):
        main(["--out", str(tmp_path / "run"), "--scenes", f"A,{d_copy}", "--images", "2"])
    assert not (tmp_path / "run").exists()


def test_grounded_train_refuses_scene_d_by_path(d_copy, tmp_path, capsys):
    from segmenters.tools import grounded_train

    with pytest.raises(SystemExit):
        grounded_train.parse_args(["--out", str(tmp_path / "run"), "--scenes", str(d_copy)])
    assert "(scene D, by its name) is held out" in capsys.readouterr().err
