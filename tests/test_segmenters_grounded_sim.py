"""grounded's default backend (sim): the shipped weights ground rendered scenes; a checkpoint written by
the trainer loads through the same path; bad weights are named; the training CLI runs and resumes."""

from __future__ import annotations

import numpy as np
import pytest

from segmenters import Query, get_segmenter
from segmenters.grounded_sim import (DEFAULT_WEIGHTS, PROBE_PHRASES, TRAIN_PHRASES, blobs, build_net,
                                     check_objects_covered, normalize_phrase, probe_phrase, save_checkpoint)
from segmenters.metrics import iou
from sim.tasks import OBJECTS
from sim.parts import PART_IDS as SIM_PART_IDS
from tests.cli_helpers import exit_code

# Mean IoU of the shipped weights on the `frames` below (scene A, seed 7; objects with >= 10 px),
# measured 0.926 / 0.831 (static / gripper; 84 / 25 scored masks), 5 of 62 absent gripper frames with a
# mask; unseen phrasings of the slider handle and the lightbulb 0.9 (static), "the crimson cube" 0.936 and "the
# magenta block" 0.931 (static; 0.0 and 0.0 with unseen=raw). Floors leave a margin.
SHIPPED_IOU_FLOOR = {"static": 0.85, "gripper": 0.70}


@pytest.fixture(scope="module")
def frames():
    from segmenters.tools.renders import load_renders

    return load_renders(["A"], 10, seed=7)


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory):
    """A random net saved as a checkpoint, with random phrase embeddings for the canonical phrases."""
    import torch

    torch.manual_seed(0)
    net = build_net(width=4, dim=8, text_dim=384)
    rng = np.random.default_rng(0)
    phrases = {normalize_phrase(TRAIN_PHRASES[o][0]): rng.normal(size=384).astype(np.float32) for o in OBJECTS}
    # an unseen phrase in the table, near the red block's embedding
    phrases["the crimson cube"] = phrases["the red block"] + 0.3 * rng.normal(size=384).astype(np.float32)
    path = tmp_path_factory.mktemp("gsim") / "tiny.pt"
    save_checkpoint(path, net, thresholds={"static": 0.5, "gripper": 0.5}, encoder="minilm:test", phrases=phrases,
                    meta={"note": "random"})
    return path


def test_phrase_sets_cover_every_object_and_the_probe_is_unseen():
    check_objects_covered()
    seen = {normalize_phrase(p) for ps in TRAIN_PHRASES.values() for p in ps}
    assert all(normalize_phrase(p) not in seen for ps in PROBE_PHRASES.values() for p in ps)
    assert normalize_phrase("The  Red block.") == "the red block"
    img = np.zeros((4, 4, 3), np.uint8)
    assert probe_phrase("red_block", img) == probe_phrase("red_block", img) in PROBE_PHRASES["red_block"]


def test_blobs_are_boxes_of_connected_regions_best_first():
    prob = np.zeros((20, 30), np.float32)
    prob[2:5, 3:8] = 0.6
    prob[10:15, 20:28] = 0.9
    prob[18, 0] = 0.95  # one pixel: below the least blob size
    boxes, scores, labels = blobs(prob, 0.5)
    assert boxes.tolist() == [[20, 10, 28, 15], [3, 2, 8, 5]] and scores.tolist() == pytest.approx([0.9, 0.6])
    assert (labels == 1).sum() == 40 and (labels == 2).sum() == 15
    assert len(blobs(prob, 0.99)[0]) == 0


def test_a_trainer_checkpoint_loads_and_runs_through_the_segmenter(frames, tiny_ckpt):
    default = get_segmenter("grounded", weights=str(tiny_ckpt), box_threshold=0.0)
    assert default.identity()["box_mask"] == "static=heat,gripper=grabcut"  # auto: per view, by measurement
    m = default.segment(frames.rgb_gripper[0], "gripper", Query("red_block"))  # GrabCut in the whole-image box
    assert m.dtype == bool and m.shape == (84, 84)
    seg = get_segmenter("grounded", weights=str(tiny_ckpt), box_threshold=0.0, box_mask="heat")
    ident = seg.identity()
    assert ident["backend"] == "sim" and len(ident["weights_sha1"]) == 12 and ident["box_mask"] == "heat"
    for view in ("static", "gripper"):
        img = frames.rgb(view)[0]
        boxes, scores, labels = seg.detect(img, view, Query("red_block"))
        assert boxes.shape == (1, 4) and labels == ["the red block"]  # threshold 0: one blob, the whole image
        mask = seg.segment(img, view, Query("red_block"))
        assert mask.dtype == bool and mask.shape == img.shape[:2] and mask.all()
        batch = seg.segment_batch(frames.rgb(view)[:2], view, Query("button"))
        assert np.array_equal(batch, np.stack([seg.segment(im, view, Query("button")) for im in frames.rgb(view)[:2]]))
    none = get_segmenter("grounded", weights=str(tiny_ckpt), box_threshold=1.0)
    assert not none.segment(frames.rgb_static[0], "static", Query("red_block")).any()
    grab = get_segmenter("grounded", weights=str(tiny_ckpt), box_threshold=0.0, box_mask="box")
    assert grab.segment(frames.rgb_static[0], "static", Query("led")).all()
    # a phrase outside the checkpoint's table needs the encoder the checkpoint names
    with pytest.raises(ValueError, match=r"trained with encoder 'minilm:test', but 'minilm' here is"):
        get_segmenter("grounded", weights=str(tiny_ckpt), prompt="phrase").segment(
            frames.rgb_static[0], "static", Query("red_block", phrase="the crimson thing"))


def test_an_unseen_phrase_is_grounded_as_its_nearest_trained_phrase(frames, tiny_ckpt):
    from segmenters.grounded_sim import SimGroundingBackend

    near = SimGroundingBackend(str(tiny_ckpt), box_threshold=0.0)
    raw = SimGroundingBackend(str(tiny_ckpt), box_threshold=0.0, unseen="raw")
    assert near.grounding_phrase("The Crimson cube.") == "the red block"
    assert near.grounding_phrase("the button") == "the button"  # trained phrases are used as they are
    assert raw.grounding_phrase("the crimson cube") == "the crimson cube"
    img = frames.rgb_static[0]
    # the logit is linear in the embedding, so the nearest phrase's map is the unseen phrase's
    assert np.array_equal(near.probabilities(img, "static", "the crimson cube"),
                          near.probabilities(img, "static", "the red block"))
    assert not np.array_equal(raw.probabilities(img, "static", "the crimson cube"),
                              raw.probabilities(img, "static", "the red block"))
    assert near.detect(img, "the crimson cube", "static")[2] == ["the red block"]  # labels say what grounded
    seg = get_segmenter("grounded", weights=str(tiny_ckpt), unseen="raw")
    assert seg.identity()["unseen"] == "raw" and get_segmenter("grounded").identity()["unseen"] == "nearest"
    with pytest.raises(ValueError, match=r"unseen='raw' is for backend 'sim'"):
        get_segmenter("grounded", backend="gdino", model="/nonexistent", unseen="raw")
    with pytest.raises(ValueError, match=r"unseen='closest' is not known; choose one of: nearest, raw"):
        SimGroundingBackend(str(tiny_ckpt), unseen="closest")


def test_bad_weights_are_named(tmp_path):
    import torch

    expected = "expected a grounded checkpoint"
    with pytest.raises(ValueError, match=rf"grounded: weights '/nonexistent.pt' do not exist; {expected}"):
        get_segmenter("grounded", weights="/nonexistent.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match=rf"grounded: weights '{junk}' could not be read \(.*\); {expected}"):
        get_segmenter("grounded", weights=str(junk))
    other = tmp_path / "other.pt"
    torch.save({"state_dict": {}}, other)
    with pytest.raises(ValueError, match=rf"grounded: '{other}' is not a grounded checkpoint; {expected}"):
        get_segmenter("grounded", weights=str(other))
    old = tmp_path / "old.pt"
    torch.save({"kind": "grounded-sim", "format": 0}, old)
    with pytest.raises(ValueError, match=r"has format 0, this code reads 1; retrain it"):
        get_segmenter("grounded", weights=str(old))


@pytest.mark.skipif(not DEFAULT_WEIGHTS.is_file(), reason="shipped weights not built yet")
def test_shipped_weights_ground_rendered_scenes(frames):
    seg = get_segmenter("grounded")
    assert seg.settings["backend"] == "sim" and seg.identity()["box_mask"] == "static=heat,gripper=grabcut"
    for view in ("static", "gripper"):
        scores, absent_hits, absent = [], 0, 0
        for i in range(len(frames)):
            img, ids = frames.rgb(view)[i], frames.seg(view)[i]
            for obj in OBJECTS:
                gt = ids == SIM_PART_IDS[obj]
                mask = seg.segment(img, view, Query(obj))
                if gt.sum() >= 10:
                    scores.append(float(iou(mask, gt)))
                elif not gt.any():
                    absent += 1
                    absent_hits += bool(mask.any())
        assert len(scores) >= 20 and np.mean(scores) >= SHIPPED_IOU_FLOOR[view], (view, np.mean(scores))
        assert absent_hits <= 0.3 * max(absent, 1), (view, absent_hits, absent)
    # unseen phrasings ("the handle of the sliding door", "the glass bulb", "the crimson cube", ...) ground
    probe = get_segmenter("grounded", prompt="probe")
    assert probe.backend.grounding_phrase("the crimson cube") in map(normalize_phrase, TRAIN_PHRASES["red_block"])
    for obj in ("slider_handle", "lightbulb"):
        hits = [iou(probe.segment(frames.rgb_static[i], "static", Query(obj)),
                    frames.seg_static[i] == SIM_PART_IDS[obj])
                for i in range(len(frames)) if (frames.seg_static[i] == SIM_PART_IDS[obj]).sum() >= 10]
        assert len(hits) >= 5 and np.mean(hits) >= 0.6, (obj, hits)
    worded = get_segmenter("grounded", prompt="phrase")
    for obj, phrase in (("red_block", "the crimson cube"), ("pink_block", "the magenta block")):
        hits = [iou(worded.segment(frames.rgb_static[i], "static", Query(obj, phrase=phrase)),
                    frames.seg_static[i] == SIM_PART_IDS[obj])
                for i in range(len(frames)) if (frames.seg_static[i] == SIM_PART_IDS[obj]).sum() >= 10]
        assert len(hits) >= 5 and np.mean(hits) >= 0.6, (obj, phrase, hits)


def test_training_cli_refuses_scene_d_and_other_settings_then_runs_tiny(tmp_path, monkeypatch):
    from segmenters.tools import grounded_train

    with pytest.raises(SystemExit):
        grounded_train.parse_args(["--out", str(tmp_path), "--scenes", "A,D"])
    with pytest.raises(SystemExit):
        grounded_train.parse_args(["--out", str(tmp_path), "--states", "0"])
    with pytest.raises(SystemExit):
        grounded_train.parse_args(["--out", str(tmp_path), "--randomize", "fog"])
    a = grounded_train.parse_args(["--out", str(tmp_path), "--randomize", "scene"])
    assert grounded_train.settings_of(a)["randomize"]["name"] == "scene"
    assert "randomize" not in grounded_train.settings_of(grounded_train.parse_args(["--out", str(tmp_path)]))
    monkeypatch.setattr(grounded_train, "THRESHOLDS", (0.5,))
    args = ["--out", str(tmp_path / "run"), "--scenes", "A", "--states", "2", "--val-states", "1", "--epochs", "1",
            "--width", "4", "--dim", "8", "--threads", "1"]
    report = grounded_train.main(args)
    assert report["epochs_done"] == 1 and report["thresholds"] == {"static": 0.5, "gripper": 0.5}
    assert (tmp_path / "run" / "grounded.pt").is_file() and (tmp_path / "run" / "report.md").is_file()
    assert set(report["validation"]) == {"canonical", "probe"}
    again = grounded_train.main(args)  # resumes: nothing left to train
    assert again["epochs_done"] == 1 and again["history"] == report["history"]
    seg = get_segmenter("grounded", weights=str(tmp_path / "run" / "grounded.pt"))
    assert seg.segment(np.zeros((84, 84, 3), np.uint8), "gripper", Query("switch")).shape == (84, 84)
    with pytest.raises(SystemExit, match="holds a run with other settings"):
        grounded_train.main([*args[:-2], "--threads", "1", "--lr", "0.01"])


def test_shipped_checkpoints_are_named_and_installed_by_the_trainer(tmp_path, monkeypatch):
    from segmenters import shipped
    from segmenters.tools import grounded_train

    with pytest.raises(ValueError, match=r"grounded weights 'nope': no shipped checkpoint of that name .*choose one "
                                         r"of sim"):
        get_segmenter("grounded", weights="nope")
    with pytest.raises(SystemExit):
        grounded_train.parse_args(["--out", str(tmp_path), "--install", "Bad-Name"])
    monkeypatch.setattr(shipped, "WEIGHTS_DIR", tmp_path / "weights")
    (tmp_path / "weights").mkdir()
    monkeypatch.setattr(grounded_train, "THRESHOLDS", (0.5,))
    grounded_train.main(["--out", str(tmp_path / "run"), "--scenes", "A", "--states", "2", "--val-states", "1",
                         "--epochs", "1", "--width", "4", "--dim", "8", "--threads", "1", "--install", "sim_test"])
    assert sorted(p.name for p in (tmp_path / "weights").iterdir()) == ["grounded_sim_test.json",
                                                                        "grounded_sim_test.md", "grounded_sim_test.pt"]
    assert shipped.shipped_names("grounded") == ["sim_test"]
    seg = get_segmenter("grounded", weights="sim_test")
    assert seg.label() == "grounded [weights=sim_test]"
    assert seg.segment(np.zeros((84, 84, 3), np.uint8), "gripper", Query("switch")).shape == (84, 84)


def test_unseen_phrase_ways_weigh_the_anchors_and_the_cli_refuses_d_and_bad_ways(frames, tiny_ckpt, capsys):
    from segmenters.tools import grounded_unseen as gu
    from segmenters.grounded_sim import SimGroundingBackend

    sims = np.array([[0.9, 0.2, 0.5], [0.1, 0.3, 0.2]])
    assert gu.anchor_weights(sims, "raw") is None
    assert gu.anchor_weights(sims, "nearest1").tolist() == [[1, 0, 0], [0, 1, 0]]
    assert gu.anchor_weights(sims, "nearest2").tolist() == [[0.5, 0, 0.5], [0, 0.5, 0.5]]
    soft = gu.anchor_weights(sims, "soft0.05")
    assert np.allclose(soft.sum(1), 1) and soft[0].argmax() == 0 and soft[0, 0] > gu.anchor_weights(sims, "soft1")[0, 0]
    for bad in ("closest", "nearest0", "soft0", "soft-1"):
        with pytest.raises(ValueError, match=rf"unknown way '{bad}'; choose raw, nearestK"):
            gu.parse_way(bad)
    assert exit_code(gu.main, ["--scenes", "A,D"]) == 2 and "scene D is held out" in capsys.readouterr().err
    assert exit_code(gu.main, ["--ways", "raw,closest"]) == 2 and "unknown way 'closest'" in capsys.readouterr().err
    # the tiny checkpoint's table: the nine canonical phrases and one probe ("the crimson cube")
    result = gu.compare(SimGroundingBackend(str(tiny_ckpt)), frames, ("raw", "nearest1"))
    for way in ("raw", "nearest1"):
        for view in ("static", "gripper"):
            assert 0.0 <= result[way][view]["macro_iou"] <= 1.0
    assert "| nearest1 |" in gu.format_table(result)


@pytest.mark.slow
def test_recipes_are_trained_on_some_training_scenes_and_scored_on_another(tiny, tmp_path, monkeypatch, capsys):
    import json

    from segmenters.tools import randomize_select as rs

    root, _ = tiny
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "rand.md"
    argv = ["--segmenter", "grounded", "--candidates", "randomize=none;randomize=photometric", "--train-scenes", "B",
            "--val-scene", "A", "--n", "2", "--data", str(root), "--runs", str(tmp_path / "runs"), "--out", str(out),
            "--trainer-args", "--states 2 --val-states 1 --epochs 1 --width 4 --dim 8 --threads 1"]
    assert rs.main(argv) == 0
    text = out.read_text()
    assert "randomize-none" in text and "randomize-photometric" in text and "(chosen)" in text
    assert "Training: randomize-none: 1 epochs, final training loss" in text
    kept = json.loads((tmp_path / "rand" / "grounded.json").read_text())
    assert len(kept) == 2 and all(set(r["scores"]) == {"aimed", "demos", "randomized", "mean"} for r in kept.values())
    assert rs.main(argv) == 0  # a rerun trains and scores nothing again
    assert "$ " not in capsys.readouterr().err.split("randomize-photometric")[-1]
    with pytest.raises(SystemExit):
        rs.main([*argv[:6], "--val-scene", "D"])
    with pytest.raises(SystemExit):
        rs.main(["--segmenter", "grounded", "--candidates", "demo_share=0.5"])
    with pytest.raises(SystemExit):
        rs.main([*argv, "--ship", "sim"])  # the default weights are not replaced
    # the chosen recipe trained on A, B, C and shipped under a name of its own
    from segmenters import shipped

    monkeypatch.setattr(shipped, "WEIGHTS_DIR", tmp_path / "weights")
    (tmp_path / "weights").mkdir()
    monkeypatch.setattr("segmenters.tools.grounded_train.THRESHOLDS", (0.5,))
    assert rs.main([*argv, "--ship", "sim_test", "--ship-args", "--states 2 --val-states 1 --epochs 1 --width 4 "
                    "--dim 8 --threads 1"]) == 0
    report = json.loads((tmp_path / "weights" / "grounded_sim_test.json").read_text())
    assert report["settings"]["scenes"] == ["A", "B", "C"]
    assert report["settings"]["randomize"]["name"] == "photometric"  # the only candidate that randomises
    assert "Shipped as `grounded:weights=sim_test`: randomize-photometric" in out.read_text()

    def killed(*a):
        raise RuntimeError("killed while training")

    monkeypatch.setattr(rs, "ship", killed)  # a ship cut short does not report itself shipped
    with pytest.raises(RuntimeError):
        rs.main([*argv, "--ship", "sim_cut"])
    assert "Being shipped (training" in out.read_text() and "weights=sim_cut`" in out.read_text()
    assert "Shipped as `grounded:weights=sim_cut`" not in out.read_text()
    rows = [{"options": {"randomize": "none"}, "scores": {"mean": 0.9}},
            {"options": {"randomize": "all"}, "scores": {"mean": 0.5}},
            {"options": {"randomize": "scene"}, "scores": {"mean": 0.6}}]
    assert rs.ship_choice(rows) == {"randomize": "scene"} and rs.ship_choice(rows[:1]) == {"randomize": "none"}
    assert get_segmenter("grounded", weights="sim_test").label() == "grounded [weights=sim_test]"


def test_training_on_demonstration_frames_names_its_data_set(tiny, tmp_path, monkeypatch):
    """--demo-share takes that share of the states from --data's demonstrations, re-rendered (in
    calvin_env for a data set recorded there); the run's settings name the data set."""
    from segmenters.tools import grounded_train
    from segmenters.tools.renders import data_digest

    data, _ = tiny
    with pytest.raises(SystemExit):
        grounded_train.parse_args(["--out", str(tmp_path), "--demo-share", "1.5"])
    with pytest.raises(SystemExit):
        grounded_train.parse_args(["--out", str(tmp_path), "--demo-share", "0.5", "--data", str(tmp_path / "none")])
    monkeypatch.setattr(grounded_train, "THRESHOLDS", (0.5,))
    args = ["--out", str(tmp_path / "run"), "--scenes", "A", "--states", "2", "--val-states", "2", "--epochs", "1",
            "--width", "4", "--dim", "8", "--threads", "1", "--demo-share", "0.5", "--data", str(data)]
    settings = grounded_train.settings_of(grounded_train.parse_args(args))
    assert settings["demo_share"] == 0.5 and settings["data"] == data_digest(data) != data.name
    report = grounded_train.main(args)
    assert report["epochs_done"] == 1 and (tmp_path / "run" / "grounded.pt").is_file()
