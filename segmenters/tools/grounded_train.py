"""Train the ``grounded`` segmenter's default backend on renders of scenes A, B, C.

    python -m segmenters.tools.grounded_train --out runs/grounded/sim --states 300 --epochs 24 --hours 0.5 --install

1. Renders (``segmenters.tools.renders``) of the training scenes, ``--states`` per scene with seed
   ``--seed``, and a validation set of ``--val-states`` per scene with another seed. Scene D is
   refused: it is the zero-shot test scene. With ``--demo-share`` that share of them are
   demonstration frames of ``--data`` re-rendered (its even windows for training, odd ones for
   validation); a data set recorded in calvin_env is re-rendered there, so ``--data
   data/calvin_env --demo-share 1`` trains on calvin_env's renders alone.
2. Every phrase of ``segmenters.grounded_sim`` (training, probe and null phrases) is embedded once
   by lang's encoder.
3. Each batch holds images of one view; each image is scored against one random training phrasing
   of each of the nine objects plus two null phrases ("the table", "the green block", ...), and the
   target of a phrase is its object's ground-truth mask pooled to the stride-2 grid (nothing for a
   null phrase or an object out of view). Loss: binary cross-entropy plus soft Dice on the pairs
   whose object is in view. The text embedding gets a little noise, so nearby phrasings stay close.
4. The threshold per view is calibrated on the validation renders: the one that maximises the mean
   frame score (IoU where the object is in view, 1 for an empty mask where it is not).
5. Report (``report.json``, ``report.md``): validation IoU per object and view for the canonical
   phrases and for the unseen probe phrasings, false positives, and ms per image on one thread.

Resumable: the state after each epoch is written atomically to ``--out/state.pt``; a rerun with the
same settings continues, with other settings it refuses. ``--install`` copies the checkpoint and
its report to ``segmenters/weights/grounded_sim.*``.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from segmenters.base import VIEWS
from sim.tasks import OBJECTS
from sim.parts import PART_IDS as SIM_PART_IDS
from sim.defaults import DEFAULT_DATA, TRAINING_SCENES

TRAIN_SCENES = TRAINING_SCENES

VAL_SEED_OFFSET = 1000
MIN_GT_PIXELS = 10
THRESHOLDS = tuple(np.round(np.arange(0.2, 0.81, 0.05), 2))
BATCH = {"static": 12, "gripper": 32}
N_NULL = 2
TEXT_NOISE = 0.03
TEXT_MIX = 0.5  # share of objects per batch whose phrase is a random blend of two of its training phrasings
POS_WEIGHT = 3.0  # BCE weight of positive cells (an object covers 0.1-2 % of an image)


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m segmenters.tools.grounded_train", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="run folder (resumes if it holds a run of the same settings)")
    ap.add_argument("--scenes", default=",".join(TRAIN_SCENES), help="training scenes (default: %(default)s; D is "
                                                                   "refused)")
    ap.add_argument("--states", type=int, default=300, help="training states per scene (two images each)")
    ap.add_argument("--val-states", type=int, default=40, help="validation states per scene")
    ap.add_argument("--epochs", type=int, default=24)
    ap.add_argument("--hours", type=float, default=0.0, help="stop after the epoch that passes this budget (0: none)")
    ap.add_argument("--width", type=int, default=16, help="net width (channels of the first layer)")
    ap.add_argument("--dim", type=int, default=32, help="region / phrase alignment dimension")
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (default 1: beside other work, two threads on these 2 cores made a small "
                         "network's step about 100x slower; the shipped weights' command gives 2, on an idle machine)")
    ap.add_argument("--encoder", default="minilm", help="lang encoder of the phrases (default: %(default)s)")
    ap.add_argument("--demo-share", type=float, default=0.0,
                    help="share of the states that are demonstration frames of --data re-rendered (in calvin_env "
                         "for a data set recorded there: training on calvin_env's renders); the rest are aimed states")
    ap.add_argument("--data", default=DEFAULT_DATA, help="--demo-share: the data set (default: %(default)s)")
    ap.add_argument("--randomize", default="none", help="domain randomisation of the training renders (not the "
                    "validation ones): a name in sim/randomizations (photometric, scene, all) or a .json path; "
                    "default none")
    ap.add_argument("--install", nargs="?", const="sim", metavar="NAME",
                    help="ship the result as segmenters/weights/grounded_NAME.{pt,json,md} (default NAME: sim, the "
                         "default weights; sim_rand: the randomised ones, weights=sim_rand)")
    args = ap.parse_args(argv)
    from sim.scene_spec import training_scenes

    try:
        args.scenes = training_scenes(args.scenes)
    except ValueError as e:
        ap.error(f"--scenes {args.scenes!r}: {e}")
    for key in ("states", "val_states", "epochs", "width", "dim", "threads"):
        if getattr(args, key) < 1:
            ap.error(f"--{key.replace('_', '-')} must be >= 1, got {getattr(args, key)}")
    if not 0.0 <= args.demo_share <= 1.0:
        ap.error(f"--demo-share {args.demo_share} must lie in [0, 1]")
    if args.demo_share > 0 and not Path(args.data).is_dir():
        ap.error(f"--data {args.data}: no data set there (make one with python -m sim.demos.collect)")
    if args.lr <= 0 or args.hours < 0:
        ap.error(f"--lr must be > 0 and --hours >= 0, got {args.lr} and {args.hours}")
    if args.install:
        from segmenters.shipped import shipped_path

        try:
            shipped_path("grounded", args.install)
        except ValueError as e:
            ap.error(f"--install: {e}")
    from sim.randomize import load_randomization

    try:
        load_randomization(args.randomize)
    except ValueError as e:
        ap.error(f"--randomize: {e}")
    return args


def settings_of(args) -> dict:
    out = {k: getattr(args, k) for k in ("scenes", "states", "val_states", "epochs", "width", "dim", "lr", "seed",
                                         "encoder")}
    if getattr(args, "randomize", "none") not in ("none", "", None):  # older runs' settings have no key
        from sim.randomize import load_randomization

        out["randomize"] = load_randomization(args.randomize).identity()
    if getattr(args, "demo_share", 0.0):  # older runs' settings have no key
        from segmenters.tools.renders import data_digest

        out["demo_share"], out["data"] = args.demo_share, data_digest(args.data)
    return out


# ----------------------------------------------------------------------------------------- data
def phrase_table(encoder: str) -> tuple[dict[str, np.ndarray], str]:
    from lang.encoders import encoder_identity, load_encoder
    from segmenters.grounded_sim import all_phrases

    phrases = all_phrases()
    emb = load_encoder(encoder).encode(phrases)
    return dict(zip(phrases, emb.astype(np.float32))), encoder_identity(encoder)


def targets(seg, stride: int):
    """(B, 9, h, w) float targets: each object's mask share per grid cell, from part ids (B, H, W)."""
    import torch
    import torch.nn.functional as F

    ids = torch.tensor([SIM_PART_IDS[o] for o in OBJECTS], dtype=seg.dtype).view(1, -1, 1, 1)
    onehot = (seg[:, None] == ids).float()
    return F.avg_pool2d(onehot, stride, stride, ceil_mode=True)


def augment(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Brightness and contrast jitter and pixel noise (hue is left alone: colour names the blocks)."""
    x = rgb.astype(np.float32)
    b = rng.uniform(0.85, 1.15, (len(x), 1, 1, 1))
    c = rng.uniform(0.85, 1.15, (len(x), 1, 1, 1))
    mean = x.mean(axis=(1, 2, 3), keepdims=True)
    x = (x - mean) * c + mean * b + rng.normal(0, 3.0, x.shape)
    return np.clip(x, 0, 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------- train
def phrase_sample(embeddings: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One training phrasing's embedding, or (share TEXT_MIX) a random blend of two, so that the text
    projection is trained between phrasings too, where unseen ones tend to fall."""
    i, j = rng.integers(len(embeddings), size=2)
    if rng.random() >= TEXT_MIX:
        return embeddings[i]
    t = rng.uniform(0.2, 0.8)
    e = t * embeddings[i] + (1 - t) * embeddings[j]
    return e / np.linalg.norm(e)


def train(args, out: Path, renders, table: dict[str, np.ndarray], log) -> tuple[object, dict]:
    import torch
    import torch.nn.functional as F

    from segmenters.grounded_sim import NULL_PHRASES, STRIDE, TRAIN_PHRASES, build_net, input_tensor, normalize_phrase

    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    net = build_net(width=args.width, dim=args.dim, text_dim=len(next(iter(table.values()))))
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=args.epochs, pct_start=0.1)
    state_path = out / "state.pt"
    history: list[dict] = []
    epoch0 = 0
    if state_path.is_file():
        state = torch.load(state_path, map_location="cpu", weights_only=False)
        net.load_state_dict(state["net"])
        opt.load_state_dict(state["opt"])
        if "sched" in state:
            sched.load_state_dict(state["sched"])
        else:  # a state written before the schedule was saved: replay its steps
            for _ in range(state["epoch"]):
                opt.step()
                sched.step()
        epoch0, history = state["epoch"], state["history"]
        log(f"resumed after epoch {epoch0}")
    train_emb = {o: np.stack([table[normalize_phrase(p)] for p in TRAIN_PHRASES[o]]) for o in OBJECTS}
    null_emb = np.stack([table[normalize_phrase(p)] for p in NULL_PHRASES])
    spent = sum(h["seconds"] for h in history)
    from tqdm import tqdm

    for epoch in range(epoch0, args.epochs):
        if args.hours and spent >= args.hours * 3600:
            log(f"time budget of {args.hours} h reached after epoch {epoch}")
            break
        rng = np.random.default_rng([args.seed, epoch])
        t0 = time.perf_counter()
        batches = []
        for view in VIEWS:
            order = rng.permutation(len(renders))
            batches += [(view, order[i:i + BATCH[view]]) for i in range(0, len(order), BATCH[view])]
        batches = [batches[i] for i in rng.permutation(len(batches))]
        net.train()
        losses = []
        for view, idx in tqdm(batches, desc=f"epoch {epoch + 1}/{args.epochs}", leave=False):
            rgb = augment(renders.rgb(view)[idx], rng)
            seg = torch.from_numpy(renders.seg(view)[idx].astype(np.int64))
            text = np.stack([phrase_sample(train_emb[o], rng) for o in OBJECTS]
                            + list(null_emb[rng.choice(len(null_emb), N_NULL, replace=False)]))
            text = text + rng.normal(0, TEXT_NOISE, text.shape).astype(np.float32)
            text /= np.linalg.norm(text, axis=1, keepdims=True)
            logits = net(input_tensor(rgb, view), torch.from_numpy(text.astype(np.float32)))
            tgt = targets(seg, STRIDE)
            tgt = torch.cat([tgt, torch.zeros(len(idx), N_NULL, *tgt.shape[-2:])], 1)
            bce = F.binary_cross_entropy_with_logits(logits, tgt, pos_weight=torch.tensor(POS_WEIGHT))
            prob = logits.sigmoid()
            inter = (prob * tgt).sum((2, 3))
            denom = prob.sum((2, 3)) + tgt.sum((2, 3))
            present = tgt.sum((2, 3)) >= 0.5
            dice = (1 - (2 * inter + 1) / (denom + 1))[present].mean() if present.any() else bce * 0
            loss = bce + dice
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        sched.step()
        seconds = time.perf_counter() - t0
        spent += seconds
        history.append({"epoch": epoch + 1, "loss": float(np.mean(losses)), "seconds": seconds,
                        "lr": float(opt.param_groups[0]["lr"])})
        log(f"epoch {epoch + 1}: loss {history[-1]['loss']:.4f} in {seconds:.0f} s")
        buf = io.BytesIO()
        torch.save({"net": net.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(), "epoch": epoch + 1,
                    "history": history}, buf)
        from sim.cache import atomic_write_bytes

        atomic_write_bytes(state_path, buf.getvalue())
    net.eval()
    return net, {"history": history, "epochs_done": len(history), "train_seconds": spent}


# ------------------------------------------------------------------------------------- evaluate
def probability_maps(net, images: np.ndarray, view: str, text: np.ndarray, batch: int = 16) -> np.ndarray:
    """(N, P, H, W) float16 probabilities of images (N, H, W, 3) against phrase embeddings (P, D)."""
    import torch

    from segmenters.grounded_sim import input_tensor, upsample_probs

    out = []
    with torch.inference_mode():
        t = torch.from_numpy(np.asarray(text, np.float32))
        for i in range(0, len(images), batch):
            logits = net(input_tensor(images[i:i + batch], view), t)
            out.append(upsample_probs(logits, images.shape[1:3]).astype(np.float16))
    return np.concatenate(out)


def best_blob_mask(prob: np.ndarray, threshold: float) -> np.ndarray:
    """The ``heat`` mask: pixels at the threshold or above inside the best blob's box (as the segmenter)."""
    from segmenters.grounded_sim import blobs

    boxes, _, _ = blobs(prob, threshold)
    out = np.zeros(prob.shape, bool)
    if len(boxes):
        x1, y1, x2, y2 = boxes[0].astype(int)
        out[y1:y2, x1:x2] = prob[y1:y2, x1:x2] >= threshold
    return out


def frame_scores(probs: np.ndarray, seg: np.ndarray, threshold: float) -> dict[str, dict[str, np.ndarray]]:
    """Per object: IoU (frames with the object in view) and empty-mask flags (frames without)."""
    from segmenters.metrics import iou

    out = {}
    for j, obj in enumerate(OBJECTS):
        gt = seg == SIM_PART_IDS[obj]
        present = gt.sum((1, 2)) >= MIN_GT_PIXELS
        absent = gt.sum((1, 2)) == 0
        masks = [best_blob_mask(probs[i, j].astype(np.float32), threshold) for i in range(len(seg))]
        out[obj] = {"iou": np.array([iou(masks[i], gt[i]) for i in np.where(present)[0]], float),
                    "fp": np.array([masks[i].any() for i in np.where(absent)[0]], float)}
    return out


def calibrate(net, val, text: np.ndarray) -> tuple[dict[str, float], dict]:
    """Per view, the threshold with the best mean frame score on the validation renders."""
    found, table = {}, {}
    for view in VIEWS:
        probs = probability_maps(net, val.rgb(view), view, text)
        rows = {}
        for t in THRESHOLDS:
            fs = frame_scores(probs, val.seg(view), float(t))
            parts = np.concatenate([np.concatenate([f["iou"], 1.0 - f["fp"]]) for f in fs.values()])
            rows[float(t)] = float(parts.mean())
        found[view] = max(rows, key=lambda t: (rows[t], -abs(t - 0.5)))
        table[view] = rows
    return found, table


def evaluate(net, val, table: dict[str, np.ndarray], thresholds: dict[str, float]) -> dict:
    """Validation IoU / FP per view and object for the canonical and the probe phrasings."""
    from segmenters.grounded_sim import PROBE_PHRASES, TRAIN_PHRASES, normalize_phrase

    out: dict = {}
    for kind, phrases in (("canonical", {o: TRAIN_PHRASES[o][:1] for o in OBJECTS}), ("probe", PROBE_PHRASES)):
        out[kind] = {}
        for view in VIEWS:
            per: dict[str, dict] = {o: {"iou": [], "fp": []} for o in OBJECTS}
            n_alt = max(len(v) for v in phrases.values())
            for a in range(n_alt):
                text = np.stack([table[normalize_phrase(phrases[o][a % len(phrases[o])])] for o in OBJECTS])
                fs = frame_scores(probability_maps(net, val.rgb(view), view, text), val.seg(view), thresholds[view])
                for o in OBJECTS:
                    per[o]["iou"] += list(fs[o]["iou"])
                    per[o]["fp"] += list(fs[o]["fp"])
            out[kind][view] = {o: {"iou": float(np.mean(v["iou"])) if v["iou"] else None,
                                   "fp": float(np.mean(v["fp"])) if v["fp"] else None} for o, v in per.items()}
            ious = [v["iou"] for v in out[kind][view].values() if v["iou"] is not None]
            out[kind][view]["macro_iou"] = float(np.mean(ious))
    return out


def latency(weights: Path, val, n: int = 20) -> dict[str, float]:
    """ms per ``segment`` call of the installed segmenter on one thread (median of ``n``)."""
    from segmenters.base import Query
    from segmenters.grounded import GroundedSegmenter

    seg = GroundedSegmenter(backend="sim", weights=str(weights))
    out = {}
    for view in VIEWS:
        ts = []
        for i in range(min(n, len(val))):
            t0 = time.perf_counter()
            seg.segment(val.rgb(view)[i], view, Query(OBJECTS[i % len(OBJECTS)]))
            ts.append(1000 * (time.perf_counter() - t0))
        out[view] = float(np.median(ts))
    return out


def markdown(report: dict) -> str:
    from segmenters.grounded_sim import PROBE_PHRASES

    s = report["settings"]
    lines = ["# grounded (backend sim): GLIP-style phrase grounding trained on A-C renders", "",
             "Made by:", "", f"    {report['command']}", "",
             f"Training: {s['states']} states per scene of {', '.join(s['scenes'])} (seed {s['seed']}; both views), "
             f"{report['epochs_done']} epochs in {report['train_seconds'] / 60:.1f} min on {report['threads']} "
             f"threads; net width {s['width']}, alignment dim {s['dim']}, {report['parameters']:,} parameters; "
             f"phrases by {report['encoder']}. Validation: {s['val_states']} other states per scene of the same "
             f"scenes (never scene D). Thresholds (calibrated on validation): "
             + ", ".join(f"{v} {t:.2f}" for v, t in report["thresholds"].items()) + ".", "",
             "IoU per object on validation frames with the object in view (>= 10 px); FP: share of frames "
             "without the object where the mask is not empty. *probe*: phrasings never used in training "
             "(two per object, e.g. " + ", ".join(f'"{PROBE_PHRASES[o][0]}"' for o in ("red_block", "drawer_handle",
                                                                                     "lightbulb")) + ").", "",
             "| object | IoU static | IoU static (probe) | IoU gripper | IoU gripper (probe) | "
             "FP static | FP gripper |",
             "|---|---|---|---|---|---|---|"]
    ev = report["validation"]
    fmt = lambda x: "-" if x is None else f"{x:.2f}"  # noqa: E731
    for o in OBJECTS:
        lines.append(f"| {o} | {fmt(ev['canonical']['static'][o]['iou'])} | {fmt(ev['probe']['static'][o]['iou'])} | "
                     f"{fmt(ev['canonical']['gripper'][o]['iou'])} | {fmt(ev['probe']['gripper'][o]['iou'])} | "
                     f"{fmt(ev['canonical']['static'][o]['fp'])} | {fmt(ev['canonical']['gripper'][o]['fp'])} |")
    lines.append(f"| **macro** | **{ev['canonical']['static']['macro_iou']:.3f}** | "
                 f"**{ev['probe']['static']['macro_iou']:.3f}** | **{ev['canonical']['gripper']['macro_iou']:.3f}** | "
                 f"**{ev['probe']['gripper']['macro_iou']:.3f}** | | |")
    lines += ["", f"ms per segment call (one thread): static {report['ms']['static']:.1f}, "
                  f"gripper {report['ms']['gripper']:.1f}.", "",
              "Loss per epoch: " + ", ".join(f"{h['loss']:.3f}" for h in report["history"]) + ".", ""]
    return "\n".join(lines)


def main(argv=None) -> dict:
    args = parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = settings_of(args)
    sfile = out / "settings.json"
    if sfile.is_file():
        old = json.loads(sfile.read_text())
        if old != settings:
            diff = {k: (old.get(k), v) for k, v in settings.items() if old.get(k) != v}
            sys.exit(f"{out} holds a run with other settings {diff} (old, new); choose another --out")
    else:
        sfile.write_text(json.dumps(settings, indent=1))
    log_file = open(out / "train.log", "a")

    def log(msg: str) -> None:
        print(msg, file=sys.stderr)
        log_file.write(msg + "\n")
        log_file.flush()

    from segmenters.grounded_sim import TRAIN_PHRASES, check_objects_covered, normalize_phrase, save_checkpoint
    from segmenters.tools.renders import mixed_renders

    check_objects_covered()
    renders = mixed_renders(args.scenes, args.states, args.seed, args.demo_share, args.data, part=0,
                            randomize=args.randomize)
    val = mixed_renders(args.scenes, args.val_states, args.seed + VAL_SEED_OFFSET, args.demo_share, args.data, part=1)
    from sim.scene_spec import HELD_OUT_SCENES

    assert not np.isin(np.concatenate([renders.scene, val.scene]), HELD_OUT_SCENES).any()
    table, enc_id = phrase_table(args.encoder)
    net, trained = train(args, out, renders, table, log)
    canon = np.stack([table[normalize_phrase(TRAIN_PHRASES[o][0])] for o in OBJECTS])
    thresholds, sweep = calibrate(net, val, canon)
    log(f"thresholds {thresholds}")
    command = "python -m segmenters.tools.grounded_train " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    meta = {"command": command, "settings": settings, "renders": {"train": renders.digest(), "val": val.digest()}}
    weights = out / "grounded.pt"
    save_checkpoint(weights, net, thresholds=thresholds, encoder=enc_id, phrases=table, meta=meta)
    report = {"command": command, "settings": settings, "threads": args.threads, "encoder": enc_id,
              "parameters": int(sum(p.numel() for p in net.parameters())), **trained,
              "thresholds": thresholds, "threshold_sweep": sweep,
              "validation": evaluate(net, val, table, thresholds), "ms": latency(weights, val)}
    (out / "report.json").write_text(json.dumps(report, indent=1))
    (out / "report.md").write_text(markdown(report))
    log(f"wrote {weights} and {out / 'report.md'}")
    if args.install:
        from segmenters.shipped import install

        log(f"installed as {install('grounded', args.install, weights)}")
    return report


if __name__ == "__main__":
    main()
