"""The fastsam backend: ultralytics FastSAM weights (ours or a real checkpoint), the prompt scorer,
box / point prompts, the clear errors, and a tiny run of the training CLI."""

from __future__ import annotations

import os

import numpy as np
import pytest

from segmenters import Query, describe, get_segmenter, list_segmenters
from segmenters.fastsam import DEFAULT_WEIGHTS, scorer_path_for

SHIPPED = DEFAULT_WEIGHTS.is_file() and scorer_path_for(DEFAULT_WEIGHTS).is_file()
needs_shipped = pytest.mark.skipif(not SHIPPED, reason=f"no shipped weights at {DEFAULT_WEIGHTS}")
# Mean IoU over the nine objects on the `frames` below with the shipped weights: static 0.83, gripper 0.72
# (measured; segmenters/weights/fastsam_sim.md has the validation numbers). Floors leave a margin.
IOU_FLOOR = {"static": 0.70, "gripper": 0.55}


@pytest.fixture(scope="module")
def frames():
    """Ten rendered states of scene A, one per aim (the interface tests' set; cached on disk)."""
    from segmenters.tools.renders import load_renders

    return load_renders(["A"], 10, seed=7)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A training run of seconds: 6 images (one state per scene and view), 1 epoch at 64 px."""
    from segmenters.tools.fastsam_train import main

    out = tmp_path_factory.mktemp("fastsam_tiny")
    report = main(["--out", str(out), "--images", "6", "--val-images", "6", "--epochs", "1", "--imgsz", "64",
                   "--batch", "6", "--scorer-epochs", "20", "--infer-sizes", "64"])
    return out, report


def test_registry_lists_fastsam_and_names_bad_options():
    assert "fastsam" in list_segmenters()
    text = describe("fastsam")
    assert "weights (str, default 'sim')" in text and "packages: ultralytics" in text
    with pytest.raises(ValueError, match=r"fastsam: option prompt='words'; choose one of: object, phrase"):
        get_segmenter("fastsam", prompt="words")
    with pytest.raises(ValueError, match=r"unknown option\(s\) 'model' for segmenter 'fastsam'; valid options: "
                                         r"weights \(str, default 'sim'\), scorer"):
        get_segmenter("fastsam", model="x.pt")
    with pytest.raises(ValueError, match="fastsam: option conf='high' is not a float"):
        get_segmenter("fastsam", conf="high")


def test_missing_and_broken_weights_are_named(tmp_path):
    with pytest.raises(ValueError, match=r"fastsam weights '/nonexistent/FastSAM-s.pt' do not exist; expected a "
                                         r"FastSAM / YOLO-seg checkpoint .*FastSAM-x.pt"):
        get_segmenter("fastsam", weights="/nonexistent/FastSAM-s.pt")
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"this is not a checkpoint" * 10)
    with pytest.raises(ValueError, match=rf"fastsam weights '{broken}' could not be loaded \(.*\); expected a FastSAM"):
        get_segmenter("fastsam", weights=str(broken))
    text = tmp_path / "weights.txt"
    text.write_text("x")
    with pytest.raises(ValueError, match=r"are not a .pt file; expected a FastSAM"):
        get_segmenter("fastsam", weights=str(text))

    from segmenters.fastsam import setup_ultralytics

    setup_ultralytics()
    from ultralytics import YOLO

    detector = tmp_path / "yolov8n.pt"
    YOLO("yolov8n.yaml").save(str(detector))  # a detection checkpoint: boxes, no masks
    with pytest.raises(ValueError, match=r"hold a Detect head, not a segmentation model; expected a FastSAM"):
        get_segmenter("fastsam", weights=str(detector))


def test_offline_setup():
    from segmenters.fastsam import setup_ultralytics

    cfg = setup_ultralytics()
    assert os.environ["YOLO_OFFLINE"] == "1" and os.environ["YOLO_CONFIG_DIR"] == str(cfg)
    assert (cfg / "Ultralytics" / "Arial.ttf").stat().st_size > 100_000


def test_training_refuses_the_held_out_scene(tmp_path):
    from segmenters.tools.fastsam_train import main

    with pytest.raises(ValueError, match="scene D is held out"):
        main(["--out", str(tmp_path), "--scenes", "A,D", "--images", "2"])


def test_training_names_a_bad_randomisation_and_refuses_other_settings_in_a_run_folder(tiny):
    from segmenters.tools.fastsam_train import main

    out, _ = tiny
    with pytest.raises(SystemExit, match="--randomize: unknown randomisation 'fog'"):
        main(["--out", str(out / "other"), "--images", "6", "--randomize", "fog"])
    with pytest.raises(SystemExit, match="holds a training run with other settings \\(epochs, randomize differ\\)"):
        main(["--out", str(out), "--images", "6", "--val-images", "6", "--epochs", "2", "--imgsz", "64",
              "--batch", "6", "--randomize", "photometric"])


def test_the_trainer_ships_its_result_under_a_name(tiny, tmp_path, monkeypatch, capsys):
    from segmenters import shipped
    from segmenters.tools.fastsam_train import main

    out, _ = tiny
    with pytest.raises(SystemExit):
        main(["--out", str(out), "--images", "6", "--install", "Rand"])
    assert "--install: shipped weights name 'Rand' must be lower-case" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"fastsam weights 'sim_test': no shipped checkpoint of that name"):
        get_segmenter("fastsam", weights="sim_test")
    monkeypatch.setattr(shipped, "WEIGHTS_DIR", tmp_path)
    main(["--out", str(out), "--images", "6", "--val-images", "6", "--epochs", "1", "--imgsz", "64",
          "--batch", "6", "--scorer-epochs", "20", "--infer-sizes", "64", "--install", "sim_test"])  # resumes, ships
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fastsam_sim_test.json", "fastsam_sim_test.md",
                                                          "fastsam_sim_test.pt", "fastsam_sim_test.scorer.json"]
    seg = get_segmenter("fastsam", weights="sim_test")
    assert seg.scorer_path == tmp_path / "fastsam_sim_test.scorer.json" and seg.label() == "fastsam [weights=sim_test]"


def test_polygon_labels_fill_back_to_the_mask():
    import cv2

    from segmenters.tools.fastsam_train import mask_polygon
    from segmenters.metrics import iou

    mask = np.zeros((40, 50), bool)
    mask[5:15, 8:20] = True
    mask[25:33, 30:45] = True  # a second blob: joined into one polygon, as ultralytics joins COCO's
    poly = mask_polygon(mask)
    assert poly.ndim == 2 and poly.shape[1] == 2 and (0 <= poly).all() and (poly <= 1).all()
    filled = np.zeros(mask.shape, np.uint8)
    cv2.fillPoly(filled, [(poly * [50, 40]).astype(np.int32)], 1)
    assert iou(filled > 0, mask) > 0.9
    assert mask_polygon(np.zeros((8, 8), bool)) is None


def test_tiny_training_writes_weights_that_load_and_segment(tiny, frames):
    from ultralytics import FastSAM

    out, report = tiny
    weights = out / "fastsam.pt"
    for name in ("fastsam.pt", "fastsam.scorer.json", "report.json", "report.md"):
        assert (out / name).is_file(), name
    assert report["scenes"] == ["A", "B", "C"] and report["data"]["train"]["images"] == 6
    assert report["yolo"]["epochs_done"] == 1 and "mask_mAP50-95" in report["validation"]
    assert "python -m segmenters.tools.fastsam_train --out" in (out / "report.md").read_text()
    assert weights.stat().st_size < 10e6
    assert FastSAM(str(weights)).task == "segment"  # ultralytics' own class reads it, as a FastSAM-s.pt

    seg = get_segmenter("fastsam", weights=str(weights))  # the scorer beside it is found
    assert seg.scorer_path == out / "fastsam.scorer.json" and seg.imgsz == {"static": 64, "gripper": 64}
    ident = seg.identity()
    assert ident["weights_sha1"] == report["weights_sha1"] and len(ident["scorer_sha1"]) == 12
    for view in ("static", "gripper"):
        rgb = frames.rgb(view)[:3]
        looped = np.stack([seg.segment(im, view, Query("red_block")) for im in rgb])
        assert looped.dtype == bool and looped.shape == rgb.shape[:3]
        assert np.array_equal(seg.segment_batch(rgb, view, Query("red_block")), looped)

    # a low confidence gives candidates even from one epoch; a zero threshold keeps the best of them
    loose = get_segmenter("fastsam", weights=str(weights), conf=0.001, threshold=0.0)
    masks, probs = loose.candidates(frames.rgb_static[:1], "static")[0]
    assert masks.ndim == 3 and masks.dtype == bool and probs.shape == (len(masks), 10)
    assert np.allclose(probs.sum(1), 1.0, atol=1e-4)
    if len(masks):
        assert loose.segment(frames.rgb_static[0], "static", Query("button")).any()


def test_box_and_point_prompts_return_masks(tiny, frames):
    out, _ = tiny
    seg = get_segmenter("fastsam", weights=str(out / "fastsam.pt"), conf=0.001)
    rgb = frames.rgb_static[0]
    by_box = seg.segment_prompt(rgb, "static", box=[40, 60, 120, 150])
    by_point = seg.segment_prompt(rgb, "static", point=[100, 100])
    by_both = seg.segment_prompt(rgb, "static", box=[[40, 60, 120, 150]], point=[[100, 100], [5, 5]], labels=[1, 0])
    for m in (by_box, by_point, by_both):
        assert m.dtype == bool and m.shape == (200, 200)
    with pytest.raises(ValueError, match=r"segment_prompt needs box="):
        seg.segment_prompt(rgb, "static")
    with pytest.raises(ValueError, match=r"box must be \[x1, y1, x2, y2\]"):
        seg.segment_prompt(rgb, "static", box=[1, 2, 3])
    with pytest.raises(ValueError, match="labels has 1 entries for 2 point"):
        seg.segment_prompt(rgb, "static", point=[[1, 2], [3, 4]], labels=[1])
    with pytest.raises(ValueError, match="text prompts need the clip option; .*pip install"):
        seg.segment_prompt(rgb, "static", text="the red block")


def test_clip_option_needs_a_file_and_the_package(tiny, tmp_path):
    import importlib.util

    out, _ = tiny
    with pytest.raises(ValueError, match="clip checkpoint '/nonexistent/ViT-B-32.pt' does not exist"):
        get_segmenter("fastsam", weights=str(out / "fastsam.pt"), clip="/nonexistent/ViT-B-32.pt")
    fake = tmp_path / "ViT-B-32.pt"
    fake.write_bytes(b"0")
    if importlib.util.find_spec("clip") is None:
        with pytest.raises(ValueError, match="the clip package is not installed; .*ultralytics/CLIP"):
            get_segmenter("fastsam", weights=str(out / "fastsam.pt"), clip=str(fake))


def test_missing_scorer_is_named(tiny):
    out, _ = tiny
    with pytest.raises(ValueError, match="fastsam prompt scorer '/nonexistent.json' does not exist"):
        get_segmenter("fastsam", weights=str(out / "fastsam.pt"), scorer="/nonexistent.json")


@needs_shipped
def test_shipped_weights_segment_scene_a(frames):
    """The default backend on rendered scene-A states: mean IoU over the objects above the floors."""
    from segmenters.metrics import MIN_GT_PIXELS, iou
    from sim.tasks import OBJECTS
    from sim.parts import PART_IDS as SIM_PART_IDS

    seg = get_segmenter("fastsam")
    assert seg.weights_path == DEFAULT_WEIGHTS and DEFAULT_WEIGHTS.stat().st_size < 10e6
    assert seg.identity()["weights_sha1"] == seg.scorer.meta["weights_sha1"]  # the scorer was calibrated on them
    for view in ("static", "gripper"):
        ious = []
        for obj in OBJECTS:
            gt = frames.seg(view) == SIM_PART_IDS[obj]
            keep = gt.sum(axis=(1, 2)) >= MIN_GT_PIXELS
            if keep.any():
                pred = seg.segment_batch(frames.rgb(view)[keep], view, Query(obj))
                ious.append(float(iou(pred, gt[keep]).mean()))
        assert np.mean(ious) > IOU_FLOOR[view], (view, np.round(ious, 3))


@needs_shipped
def test_shipped_weights_give_nothing_for_an_object_out_of_view():
    """A block parked far off the desk is in neither view: all-False masks; the red block is found."""
    from sim import state as S
    from sim.world import DeskWorld
    from tests.sim_helpers import base_scene_obs

    from segmenters.metrics import iou
    from sim.parts import PART_IDS as SIM_PART_IDS

    seg = get_segmenter("fastsam")
    w = DeskWorld("B")
    try:
        scene = base_scene_obs(w)
        scene[S.block_slice("pink")] = [1.5, 1.5, 0.02, 0, 0, 0]
        w.set_state(w.neutral_robot_obs, scene)
        for view, out in (("static", w.render_static(segmentation=True)),
                          ("gripper", w.render_gripper(segmentation=True))):
            assert not seg.segment(out["rgb"], view, Query("pink_block")).any(), view
            red = seg.segment(out["rgb"], view, Query("red_block"))
            assert iou(red, out["seg"] == SIM_PART_IDS["red_block"]) > 0.7, view
    finally:
        w.close()


# Mean IoU on the grasp close-ups below (TCP 0-1 cm above the block's centre, scene A), measured:
# the shipped weights 0.83; the first shipped ones (aimed renders only, 10-28 cm) 0.25, with IoU 0 for
# four of the six frames (no candidate mask covered a block of 900-1450 pixels).
CLOSE_UP_FLOOR = 0.6


@needs_shipped
def test_shipped_weights_segment_blocks_in_grasp_close_ups():
    """The close-up weakness of the first weights stays fixed: blocks filling the gripper camera."""
    from sim.start_states import random_scene_obs
    from sim.world import DeskWorld

    from segmenters.metrics import iou
    from sim.parts import PART_IDS as SIM_PART_IDS
    from segmenters.tools.renders import object_position, robot_obs_at

    seg = get_segmenter("fastsam")
    w = DeskWorld("A")
    ious, areas = [], []
    try:
        for i in range(6):
            rng = np.random.default_rng([5, i])
            scene = random_scene_obs(w.scene, rng)
            block = ("red_block", "blue_block", "pink_block")[i % 3]
            w.set_state(w.neutral_robot_obs, scene)
            robot, miss = robot_obs_at(w, object_position(w, scene, block) + [0, 0, 0.01 * (i // 3)],
                                       yaw=rng.uniform(-1, 1))
            assert miss < 0.01
            w.set_state(robot, scene)
            out = w.render_gripper(segmentation=True)
            gt = out["seg"] == SIM_PART_IDS[block]
            areas.append(int(gt.sum()))
            ious.append(float(iou(seg.segment(out["rgb"], "gripper", Query(block)), gt)))
    finally:
        w.close()
    assert min(areas) > 600  # close-ups: the block covers more than the first weights could find
    assert np.mean(ious) > CLOSE_UP_FLOOR, np.round(ious, 2)


@needs_shipped
def test_phrase_prompt_maps_instructions_to_objects(frames):
    from sim.tasks import OBJECTS

    seg = get_segmenter("fastsam", prompt="phrase")
    for phrase, obj in (("lift the red block", "red_block"), ("open the drawer", "drawer_handle"),
                        ("push the button", "button")):
        assert OBJECTS[int(np.argmax(seg.scorer.phrase_weights(seg._encode(phrase))))] == obj, phrase
    rgb = frames.rgb_static[0]
    by_phrase = seg.segment(rgb, "static", Query("red_block", phrase="lift the red block"))
    by_object = get_segmenter("fastsam").segment(rgb, "static", Query("red_block"))
    assert by_phrase.dtype == bool and np.array_equal(by_phrase, by_object)


@needs_shipped
def test_shipped_prompts_find_the_red_block(frames):
    from segmenters.metrics import iou
    from sim.parts import PART_IDS as SIM_PART_IDS

    seg = get_segmenter("fastsam")
    i = int(np.argmax((frames.seg_static == SIM_PART_IDS["red_block"]).sum(axis=(1, 2))))
    gt = frames.seg_static[i] == SIM_PART_IDS["red_block"]
    ys, xs = np.nonzero(gt)
    box = seg.segment_prompt(frames.rgb_static[i], "static", box=[xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
    point = seg.segment_prompt(frames.rgb_static[i], "static", point=[int(np.median(xs)), int(np.median(ys))])
    assert iou(box, gt) > 0.5 and iou(point, gt) > 0.5
