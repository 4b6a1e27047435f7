"""Train fastsam's weights and its prompt scorer on renders of scenes A, B, C (never D).

    python -m segmenters.tools.fastsam_train --out runs/fastsam/sim --images 600 --epochs 30
    python -m segmenters.tools.fastsam_train --out /tmp/fastsam_tiny --images 6 --epochs 1 --imgsz 64   # seconds

1. Renders (``segmenters.tools.renders.load_renders``: random resets, the gripper aimed at each object in
   turn, both views) of the training scenes, seed ``--seed``, and a validation set of the same
   scenes with another seed. Scene D, the zero-shot split, is refused. With ``--demo-share F`` a
   share F of them are frames of the data set's A-C demonstrations re-rendered with ground truth
   (``load_demo_states``: grasp and carry close-ups, which the aimed states never show); training
   and validation take them from alternate windows.
2. Ground-truth instance masks from the simulator's part-id images (the nine objects of interest,
   the drawer and the slider door; one instance per part) become YOLO-seg polygon labels of one
   class, "object" (FastSAM is class-agnostic).
3. ultralytics trains a nano YOLO-seg (``yolov8n-seg.yaml``, built offline) on the CPU: amp=False,
   workers=0. An interrupted run resumes from ``OUT/yolo/weights/last.pt`` when the same command
   is run again. The best checkpoint, which ``FastSAM(path)`` loads, is copied to ``OUT/fastsam.pt``.
4. The prompt scorer (``segmenters.fastsam_scorer``) is trained on FastSAM's own predicted masks on
   the training renders, labelled by the ground-truth part they match (IoU >= 0.5; masks matching
   nothing are "none"), plus the ground-truth masks themselves; its threshold and the inference
   size (1, 1.5 or 2 times ``--imgsz``) are calibrated per view on FastSAM's masks of the
   validation renders. Written to ``OUT/fastsam.scorer.json``.
5. ``OUT/report.json`` and ``OUT/report.md``: the command, images, epochs, seconds, ultralytics'
   mask mAP on the validation renders, the scorer's accuracy and per-object IoU, latency.

To ship: ``--install NAME`` copies ``fastsam.pt``, ``fastsam.scorer.json`` and the report to
``segmenters/weights/fastsam_NAME.{pt,scorer.json,json,md}`` (``sim``: the default weights;
``sim_rand``: the randomised ones, ``weights=sim_rand``).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from segmenters.base import VIEWS
from sim.tasks import OBJECTS
from sim.parts import PART_IDS as SIM_PART_IDS
from sim.defaults import DEFAULT_DATA

INSTANCE_PARTS: tuple[str, ...] = (*OBJECTS, "drawer", "slider")  # what "segment everything" should find
MIN_INSTANCE_PX = 4
VAL_SEED_OFFSET = 1000
MATCH_IOU, UNMATCHED_IOU = 0.5, 0.2


# ------------------------------------------------------------------------------ data
def split_renders(scenes: list[str], images: int, seed: int, demo_share: float = 0.0, data: str | Path = "",
                  part: int = 0, randomize=None):
    """Renders of ``scenes`` giving at least ``images`` images (two per state: both views), as
    ``segmenters.tools.renders.mixed_renders`` makes them."""
    from segmenters.tools.renders import mixed_renders

    per_scene = max(1, math.ceil(images / (2 * len(scenes))))
    return mixed_renders(scenes, per_scene, seed, demo_share, data, part=part, randomize=randomize)


def mask_polygon(mask: np.ndarray) -> np.ndarray | None:
    """One polygon (N, 2), normalised x y, of a bool mask: contours traced at 4x so that a polygon
    filled as ultralytics fills labels gives back the pixels; several blobs are joined the way
    ultralytics joins COCO's multi-part masks. None when nothing is left."""
    import cv2
    from ultralytics.data.converter import merge_multi_segment

    H, W = mask.shape
    up = cv2.resize(mask.astype(np.uint8), (4 * W, 4 * H), interpolation=cv2.INTER_NEAREST)
    contours, _ = cv2.findContours(up, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    segs = [(c.reshape(-1, 2).astype(np.float64) + 0.5) / 4.0 for c in contours if len(c) >= 3]
    if not segs:
        return None
    if len(segs) > 1:
        segs = [np.concatenate(merge_multi_segment([s.reshape(-1).tolist() for s in segs]), axis=0)]
    poly = segs[0] / [W, H]
    return np.clip(poly, 0.0, 1.0)


def instances(seg: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """(part, bool mask) of each instance part with at least MIN_INSTANCE_PX pixels."""
    out = []
    for part in INSTANCE_PARTS:
        m = seg == SIM_PART_IDS[part]
        if m.sum() >= MIN_INSTANCE_PX:
            out.append((part, m))
    return out


def write_split(root: Path, split: str, renders) -> dict:
    """PNG images and YOLO-seg label files of one split; returns counts and the labels' fidelity
    (mean IoU of each polygon, filled as ultralytics fills it, with its ground-truth mask)."""
    import cv2
    from tqdm import tqdm

    from segmenters.metrics import iou

    img_dir, lab_dir = root / "images" / split, root / "labels" / split
    for d in (img_dir, lab_dir):
        shutil.rmtree(d, ignore_errors=True)
        d.mkdir(parents=True)
    n_img, n_inst, fidelity = 0, 0, []
    for i in tqdm(range(len(renders)), desc=f"labels {split}", leave=False):
        for view in VIEWS:
            rgb, seg = renders.rgb(view)[i], renders.seg(view)[i]
            name = f"{renders.scene[i]}_{i:05d}_{view}"
            cv2.imwrite(str(img_dir / f"{name}.png"), rgb[..., ::-1])
            lines = []
            H, W = seg.shape
            for part, m in instances(seg):
                poly = mask_polygon(m)
                if poly is None:
                    continue
                lines.append("0 " + " ".join(f"{x:.5f} {y:.5f}" for x, y in poly))
                filled = np.zeros((H, W), np.uint8)
                cv2.fillPoly(filled, [(poly * [W, H]).astype(np.int32)], 1)
                fidelity.append(float(iou(filled > 0, m)))
            (lab_dir / f"{name}.txt").write_text("".join(line + "\n" for line in lines))
            n_img += 1
            n_inst += len(lines)
    return {"images": n_img, "instances": n_inst, "label_iou_mean": float(np.mean(fidelity)) if fidelity else None,
            "label_iou_p05": float(np.percentile(fidelity, 5)) if fidelity else None}


# ----------------------------------------------------------------------------- YOLO
def train_yolo(out: Path, data_yaml: Path, args) -> dict:
    """Train (or resume, or skip when finished) the YOLO-seg model under ``out/yolo``."""
    import torch
    from ultralytics import YOLO

    last = out / "yolo" / "weights" / "last.pt"
    started = time.time()
    state = "trained"
    if last.exists():
        epoch = torch.load(last, map_location="cpu", weights_only=False).get("epoch", -1)
        if epoch == -1:
            state = "already finished"
        else:
            print(f"resuming {last} after epoch {epoch + 1}", file=sys.stderr)
            YOLO(str(last)).train(resume=True, workers=0, device="cpu", plots=False)
            state = f"resumed after epoch {epoch + 1}"
    else:
        model = YOLO(args.model)
        model.train(data=str(data_yaml), epochs=args.epochs, imgsz=args.imgsz, batch=args.batch, workers=0,
                    device="cpu", amp=False, project=str(out.resolve()), name="yolo", exist_ok=True, plots=False,
                    seed=args.seed, deterministic=True, single_cls=True, patience=max(args.epochs, 1),
                    close_mosaic=min(10, args.epochs // 4), time=args.hours or None, verbose=False)
    best = out / "yolo" / "weights" / "best.pt"
    if not best.exists():
        raise RuntimeError(f"training wrote no {best}")
    ckpt = torch.load(best, map_location="cpu", weights_only=False)
    csv = out / "yolo" / "results.csv"
    rows = [line.split(",") for line in csv.read_text().strip().splitlines()] if csv.exists() else []
    epochs_done = len(rows) - 1 if rows else None
    train_seconds = None
    if len(rows) > 1 and "time" in rows[0]:  # seconds since the (re)start: sum over the runs that resumed
        t = [float(r[rows[0].index("time")]) for r in rows[1:]]
        train_seconds = round(sum(b - a if b >= a else b for a, b in zip([0.0, *t[:-1]], t)), 1)
    shutil.copyfile(best, out / "fastsam.pt")
    return {"state": state, "seconds_this_run": round(time.time() - started, 1), "epochs_done": epochs_done,
            "train_seconds": train_seconds,
            "train_args": {k: ckpt.get("train_args", {}).get(k) for k in ("epochs", "imgsz", "batch", "seed", "time")}}


def validate(weights: Path, data_yaml: Path, imgsz: int, batch: int) -> dict:
    """ultralytics' validation of ``weights`` on the validation split: box and mask mAP."""
    from ultralytics import YOLO

    # an absolute project: ultralytics puts relative ones under its own runs folder
    m = YOLO(str(weights)).val(data=str(data_yaml), imgsz=imgsz, batch=batch, device="cpu", workers=0,
                                plots=False, verbose=False, single_cls=True, split="val",
                                project=str(weights.parent.resolve()), name="yolo_val", exist_ok=True)
    d = m.results_dict
    pick = {"box_mAP50": "metrics/mAP50(B)", "box_mAP50-95": "metrics/mAP50-95(B)",
            "mask_mAP50": "metrics/mAP50(M)", "mask_mAP50-95": "metrics/mAP50-95(M)",
            "mask_precision": "metrics/precision(M)", "mask_recall": "metrics/recall(M)"}
    return {k: round(float(d[v]), 4) for k, v in pick.items() if v in d}


# --------------------------------------------------------------------------- scorer
def candidate_frames(model, renders, imgsz: int, conf: float, iou: float, desc: str):
    """Per image: (view, FastSAM's candidate masks, their features, part-id image, RGB image)."""
    from tqdm import tqdm

    from segmenters.fastsam import predict, result_masks
    from segmenters.fastsam_scorer import mask_features

    frames = []
    for view in VIEWS:
        rgb, seg = renders.rgb(view), renders.seg(view)
        for i in tqdm(range(0, len(rgb), 16), desc=f"{desc} {view}", leave=False):
            chunk = rgb[i:i + 16]
            for j, res in enumerate(predict(model, list(chunk), imgsz=imgsz, conf=conf, iou=iou)):
                masks = result_masks(res, chunk[j].shape[:2])
                frames.append((view, masks, mask_features(chunk[j], masks, view), seg[i + j], chunk[j]))
    return frames


def label_candidates(masks: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Class index (into CLASSES) of each candidate by the ground-truth part it matches; -1: ambiguous
    (best IoU between UNMATCHED_IOU and MATCH_IOU), left out of training."""
    from segmenters.fastsam_scorer import CLASSES, NULL
    from segmenters.metrics import iou

    gts = instances(seg)
    labels = np.full(len(masks), CLASSES.index(NULL))
    if not gts or not len(masks):
        return labels
    ious = np.stack([iou(masks, m) for _, m in gts], axis=1)  # (K, G)
    best = ious.argmax(1)
    for k in range(len(masks)):
        v, part = ious[k, best[k]], gts[best[k]][0]
        if v >= MATCH_IOU:
            labels[k] = CLASSES.index(part) if part in OBJECTS else CLASSES.index(NULL)
        elif v >= UNMATCHED_IOU:
            labels[k] = -1
    return labels


def scorer_training_set(frames) -> tuple[np.ndarray, np.ndarray, dict]:
    """Features and labels of the predicted candidates plus the ground-truth masks."""
    from segmenters.fastsam_scorer import CLASSES, NULL, mask_features

    xs, ys = [], []
    n_pred = n_gt = n_skip = 0
    for view, masks, feats, seg, rgb in frames:
        labels = label_candidates(masks, seg)
        keep = labels >= 0
        xs.append(feats[keep])
        ys.append(labels[keep])
        n_pred += int(keep.sum())
        n_skip += int((~keep).sum())
        gts = instances(seg)
        if gts:
            xs.append(mask_features(rgb, np.stack([m for _, m in gts]), view))
            ys.append(np.array([CLASSES.index(p) if p in OBJECTS else CLASSES.index(NULL) for p, _ in gts]))
            n_gt += len(gts)
    return (np.concatenate(xs).astype(np.float32), np.concatenate(ys).astype(np.int64),
            {"predicted_masks": n_pred, "ground_truth_masks": n_gt, "ambiguous_left_out": n_skip})


def scorer_accuracy(scorer, frames) -> dict:
    """On validation candidates that match a ground-truth part: share whose top class is right."""
    from segmenters.fastsam_scorer import CLASSES

    right = total = 0
    per_view = {}
    for view in VIEWS:
        r = t = 0
        for v, masks, feats, seg, _ in frames:
            if v != view or not len(masks):
                continue
            labels = label_candidates(masks, seg)
            keep = labels >= 0
            if keep.any():
                pred = scorer.probabilities(feats[keep]).argmax(1)
                r += int((pred == labels[keep]).sum())
                t += int(keep.sum())
        per_view[view] = {"masks": t, "accuracy": round(r / t, 4) if t else None}
        right, total = right + r, total + t
    return {"classes": list(CLASSES), "masks": total, "accuracy": round(right / total, 4) if total else None,
            "per_view": per_view}


# ---------------------------------------------------------------------------- report
def latency(weights: Path, renders, n: int = 20) -> dict:
    """Milliseconds per ``segment`` call on new images (FastSAM + features + scorer), one thread."""
    import torch

    from segmenters.base import Query
    from segmenters.fastsam import FastSAMSegmenter

    torch.set_num_threads(1)
    seg = FastSAMSegmenter(weights=str(weights))
    out = {}
    for view in VIEWS:
        rgb = renders.rgb(view)[:n]
        seg.segment(rgb[0], view, Query("red_block"))  # warm-up
        t0 = time.perf_counter()
        for im in rgb:
            seg._cache.clear()
            seg.segment(im, view, Query("red_block"))
        out[view] = round(1000 * (time.perf_counter() - t0) / len(rgb), 1)
    return out


def markdown(report: dict) -> str:
    r = report
    f = lambda v, d=3: "-" if v is None else (f"{v:.{d}f}" if isinstance(v, float) else str(v))  # noqa: E731
    L = ["# fastsam: training report", "", "Made by:", "", f"    {r['command']}", "",
         f"Scenes {', '.join(r['scenes'])} only (D is the held-out zero-shot scene). Seed {r['seed']} for the "
         f"training renders, {r['seed'] + VAL_SEED_OFFSET} for validation.", "",
         "| | train | val |", "|---|---|---|"]
    for key in ("images", "instances", "label_iou_mean"):
        L.append(f"| {key} | {f(r['data']['train'].get(key))} | {f(r['data']['val'].get(key))} |")
    y = r["yolo"]
    hours = f", --hours {r['hours']}: ultralytics sets the count to fill the time" if r.get("hours") else ""
    L += ["", f"Model: `{r['model']}` (class-agnostic, one class \"object\"), imgsz {r['imgsz']}, batch {r['batch']}, "
              f"{y['epochs_done']} epochs (--epochs {r['epochs']}{hours}; {y['state']}); CPU, amp off, "
              f"{f(y['train_seconds'], 0)} s of training.",
          f"Weights: `fastsam.pt`, {r['weights_mb']:.1f} MB, sha1 {r['weights_sha1']}.", "",
          "Seconds of this run: " + ", ".join(f"{k} {v:.0f}" for k, v in r["seconds"].items()) + ".", "",
          "ultralytics validation (val renders):", "", "| metric | value |", "|---|---|"]
    L += [f"| {k} | {v:.4f} |" for k, v in r["validation"].items()]
    s = r["scorer"]
    L += ["", f"Prompt scorer: trained on {s['train']['predicted_masks']} predicted + "
              f"{s['train']['ground_truth_masks']} ground-truth masks ({s['train']['ambiguous_left_out']} ambiguous "
              f"left out); top-class accuracy on {s['accuracy']['masks']} matched validation masks: "
              f"{f(s['accuracy']['accuracy'])} (static {f(s['accuracy']['per_view']['static']['accuracy'])}, "
              f"gripper {f(s['accuracy']['per_view']['gripper']['accuracy'])}).", "",
          "Calibrated on the validation renders (frame score: mean of IoU where the object is in view, of "
          "[empty mask] where it is absent):", ""]
    for view in VIEWS:
        c = s["calibration"][view]
        by = ", ".join(f"{z} px {f(v)}" for z, v in c["frame_score_by_imgsz"].items())
        L += [f"{view}: inference size {c['imgsz']} px, threshold {c['threshold']}, frame score {f(c['frame_score'])} "
              f"(by size: {by})", "",
              "| object | in view | IoU | absent | FP rate |", "|---|---|---|---|---|"]
        L += [f"| {o} | {d['in_view']} | {f(d['iou'])} | {d['absent']} | {f(d['false_positive_rate'])} |"
              for o, d in c["objects"].items()]
        L.append("")
    L += [f"Latency per segment call, one thread: static {r['latency_ms']['static']} ms, gripper "
          f"{r['latency_ms']['gripper']} ms.", ""]
    return "\n".join(L)


# ------------------------------------------------------------------------------ main
def infer_sizes(args) -> list[int]:
    """Inference sizes to calibrate: ``--infer-sizes``, else 1, 1.5 and 2 times the training size."""
    if args.infer_sizes:
        return sorted({int(v) for v in args.infer_sizes.split(",")})
    return sorted({32 * round(args.imgsz * f / 32) for f in (1.0, 1.5, 2.0)})


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m segmenters.tools.fastsam_train", description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, type=Path, help="output folder (data, ultralytics run, weights, report)")
    p.add_argument("--images", type=int, default=600, help="training images, both views counted (default 600)")
    p.add_argument("--val-images", type=int, default=0, help="validation images (default: a fifth, at least 6)")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--imgsz", type=int, default=224, help="training and inference size, a multiple of 32")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--seed", type=int, default=2, help="render and training seed (the benchmark renders seed 0)")
    p.add_argument("--scenes", default="A,B,C", help="training scenes (A, B, C; D is refused)")
    p.add_argument("--demo-share", type=float, default=0.0,
                   help="share of the renders that are demonstration frames of --data re-rendered (grasp and carry "
                        "close-ups; A-C only), the rest aimed states (default 0)")
    p.add_argument("--randomize", default="none", help="domain randomisation of the training renders (not the "
                   "validation ones): a name in sim/randomizations (photometric, scene, all) or a .json path; "
                   "default none")
    p.add_argument("--data", default=DEFAULT_DATA, help="--demo-share: the data set (default: %(default)s)")
    p.add_argument("--model", default="yolov8n-seg.yaml", help="ultralytics model YAML (built offline)")
    p.add_argument("--hours", type=float, default=0.0, help="stop training after this many hours (ultralytics' time=)")
    p.add_argument("--scorer-epochs", type=int, default=300)
    p.add_argument("--install", metavar="NAME", help="ship the result as segmenters/weights/fastsam_NAME.* "
                                                     "(sim: the default weights; sim_rand: the randomised ones)")
    p.add_argument("--conf", type=float, default=0.25, help="FastSAM confidence for the scorer's candidate masks")
    p.add_argument("--infer-sizes", default="", help="inference sizes to calibrate per view, e.g. 224,320 "
                                                     "(default: 1, 1.5 and 2 times --imgsz)")
    a = p.parse_args(argv)
    if a.infer_sizes and not all(v.strip().isdigit() and int(v) % 32 == 0 for v in a.infer_sizes.split(",")):
        p.error(f"--infer-sizes {a.infer_sizes!r} must be multiples of 32, comma-separated")
    if a.imgsz % 32 or a.imgsz < 32:
        p.error(f"--imgsz {a.imgsz} must be a positive multiple of 32")
    if a.install:
        from segmenters.shipped import shipped_path

        try:
            shipped_path("fastsam", a.install)
        except ValueError as e:
            p.error(f"--install: {e}")
    if a.images < 1 or a.epochs < 1:
        p.error("--images and --epochs must be >= 1")
    if not 0.0 <= a.demo_share <= 1.0:
        p.error(f"--demo-share {a.demo_share} must lie in [0, 1]")
    return a


def main(argv=None) -> dict:
    args = parse_args(argv)
    from segmenters.fastsam import file_digest, load_fastsam, setup_ultralytics
    from segmenters.fastsam_scorer import calibrate, train_scorer
    from segmenters.tools.hsv_fit import check_training_scenes

    scenes = check_training_scenes([s.strip() for s in args.scenes.split(",") if s.strip()])
    command = "python -m segmenters.tools.fastsam_train " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    setup_ultralytics()
    import torch

    torch.set_num_threads(1)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    seconds = {}
    t0 = time.time()
    val_images = args.val_images or max(6, args.images // 5)
    from sim.randomize import load_randomization

    try:
        rand = load_randomization(args.randomize)
    except ValueError as e:
        raise SystemExit(f"error: --randomize: {e}") from e
    settings = {"scenes": scenes, "images": args.images, "val_images": val_images, "epochs": args.epochs,
                "imgsz": args.imgsz, "batch": args.batch, "seed": args.seed, "demo_share": args.demo_share,
                "model": args.model, "randomize": rand.identity() if rand else None}
    sfile = out / "settings.json"
    if sfile.is_file():
        old = json.loads(sfile.read_text())
        if {k: old.get(k) for k in settings} != json.loads(json.dumps(settings)):
            diff = sorted(k for k in settings if old.get(k) != json.loads(json.dumps(settings))[k])
            raise SystemExit(f"error: {out} holds a training run with other settings ({', '.join(diff)} differ); "
                             "choose another --out or the same settings to resume it")
    else:
        from sim.cache import atomic_write_text

        atomic_write_text(sfile, json.dumps(settings, indent=1) + "\n")
    try:
        train_r = split_renders(scenes, args.images, args.seed, args.demo_share, args.data, part=0, randomize=rand)
        val_r = split_renders(scenes, val_images, args.seed + VAL_SEED_OFFSET, args.demo_share, args.data, part=1)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from e
    root = out / "data"
    data = {"train": write_split(root, "train", train_r), "val": write_split(root, "val", val_r)}
    data_yaml = root / "data.yaml"
    data_yaml.write_text(f"path: {root.resolve()}\ntrain: images/train\nval: images/val\nnames:\n  0: object\n")
    seconds["data"] = time.time() - t0

    t0 = time.time()
    yolo = train_yolo(out, data_yaml, args)
    seconds["train"] = time.time() - t0
    weights = out / "fastsam.pt"
    t0 = time.time()
    validation = validate(weights, data_yaml, args.imgsz, args.batch)
    seconds["validate"] = time.time() - t0

    t0 = time.time()
    model = load_fastsam(weights)
    train_frames = candidate_frames(model, train_r, args.imgsz, args.conf, 0.7, "candidates train")
    x, y, counts = scorer_training_set(train_frames)
    scorer = train_scorer(x, y, epochs=args.scorer_epochs, seed=args.seed)
    # inference size and threshold per view, on FastSAM's masks of the validation renders at each size
    sizes = infer_sizes(args)
    by_size, val_frames = {}, None
    for sz in sizes:
        frames = candidate_frames(model, val_r, sz, args.conf, 0.7, f"candidates val {sz}px")
        by_size[sz] = calibrate(scorer, [f[:4] for f in frames])
        if sz == args.imgsz:
            val_frames = frames
    calibration = {}
    for view in VIEWS:
        best = max(by_size[z][view]["frame_score"] for z in sizes)
        size = min(z for z in sizes if by_size[z][view]["frame_score"] >= best - 0.005)  # the cheapest near the best
        calibration[view] = {**by_size[size][view], "imgsz": size,
                             "frame_score_by_imgsz": {z: by_size[z][view]["frame_score"] for z in sizes}}
        scorer.thresholds[view] = calibration[view]["threshold"]
        scorer.imgsz[view] = size
    scorer.meta.update(counts, weights_sha1=file_digest(weights), command=command)
    scorer.save(out / "fastsam.scorer.json")
    from segmenters.fastsam_scorer import PromptScorer

    scorer = PromptScorer.load(out / "fastsam.scorer.json")
    accuracy = scorer_accuracy(scorer, val_frames or candidate_frames(model, val_r, args.imgsz, args.conf, 0.7, "val"))
    seconds["scorer"] = time.time() - t0
    report = {"command": command, "scenes": scenes, "seed": args.seed, "demo_share": args.demo_share,
              "randomize": rand.identity() if rand else None,
              "model": args.model, "imgsz": args.imgsz,
              "batch": args.batch, "epochs": args.epochs, "hours": args.hours, "data": data, "yolo": yolo,
              "validation": validation, "weights_mb": weights.stat().st_size / 1e6,
              "weights_sha1": file_digest(weights),
              "scorer": {"train": counts, "accuracy": accuracy, "calibration": calibration,
                         "thresholds": scorer.thresholds, "imgsz": scorer.imgsz, "scale": scorer.scale},
              "seconds": {k: round(v, 1) for k, v in seconds.items()},
              "latency_ms": latency(weights, val_r)}
    from sim.cache import atomic_write_text

    atomic_write_text(out / "report.json", json.dumps(report, indent=1))
    atomic_write_text(out / "report.md", markdown(report))
    print(markdown(report))
    if args.install:
        from segmenters.shipped import install

        print("installed as", install("fastsam", args.install, weights))
    return report


if __name__ == "__main__":
    main()
