"""How ``grounded`` (backend sim) aligns a phrase it was not trained on, and the measurement that picks the way.

The net's logit for a phrase is linear in the phrase's sentence embedding (a linear projection,
a dot product with the region features, a linear bias), so aligning a weighted mean of trained
phrases' embeddings is the same weighted mean of their logit maps. The ways compared, for each
unseen phrase (``PROBE_PHRASES``) against the anchors (the trained phrasings and null phrases):

- ``raw``: the phrase's own embedding through the learned projection;
- ``nearestK``: the mean of the K anchors nearest by cosine similarity (``nearest1`` is the
  segmenter's ``unseen=nearest``);
- ``softT``: softmax(cosine / T)-weighted mean of all anchors.

``python -m segmenters.tools.grounded_unseen`` scores each way on renders of scenes A-C (never D):
the mask of the best blob of the phrase's map (the ``heat`` way, at the checkpoint's threshold per
view), IoU with the object's ground truth on frames with at least 10 of its pixels, mean over
the probe phrases.
"""

from __future__ import annotations

import argparse
import json
import re
import sys

import numpy as np

DEFAULT_WAYS = ("raw", "nearest1", "nearest3", "soft0.01", "soft0.03", "soft0.1")


def parse_way(way: str) -> tuple[str, float]:
    """``"raw"`` -> ("raw", 0); ``"nearest3"`` -> ("nearest", 3); ``"soft0.05"`` -> ("soft", 0.05)."""
    m = re.fullmatch(r"(raw)|nearest(\d+)|soft(\d*\.?\d+)", way)
    if not m or (m.group(2) is not None and int(m.group(2)) < 1) or (m.group(3) is not None and float(m.group(3)) <= 0):
        raise ValueError(f"unknown way {way!r}; choose raw, nearestK (K >= 1) or softT (T > 0)")
    if m.group(1):
        return "raw", 0.0
    return ("nearest", float(m.group(2))) if m.group(2) is not None else ("soft", float(m.group(3)))


def anchor_weights(sims: np.ndarray, way: str) -> np.ndarray | None:
    """(P, A) weights over the anchors for phrases with cosine similarities ``sims`` (P, A); None for raw."""
    kind, value = parse_way(way)
    if kind == "raw":
        return None
    if kind == "nearest":
        k = min(int(value), sims.shape[1])
        w = np.zeros(sims.shape, dtype=np.float32)
        for i, row in enumerate(sims):
            w[i, np.argsort(-row, kind="stable")[:k]] = 1.0 / k
        return w
    e = np.exp((sims - sims.max(1, keepdims=True)) / value)
    return (e / e.sum(1, keepdims=True)).astype(np.float32)


def compare(backend, renders, ways=DEFAULT_WAYS, batch: int = 16) -> dict:
    """{way: {view: {"macro_iou": float, "phrases": {phrase: iou}}}} on ``renders``."""
    import torch
    import torch.nn.functional as F

    from segmenters.grounded_sim import PROBE_PHRASES, anchor_phrases, input_tensor, normalize_phrase
    from segmenters.tools.grounded_train import best_blob_mask
    from segmenters.metrics import iou
    from sim.parts import PART_IDS as SIM_PART_IDS

    known = backend.phrases()
    anchors = [p for p in anchor_phrases() if p in known]
    probes = [(o, normalize_phrase(p)) for o, ps in PROBE_PHRASES.items() for p in ps if normalize_phrase(p) in known]
    A = np.stack([backend.embed(p) for p in anchors])
    P = np.stack([backend.embed(p) for _, p in probes])
    sims = (P / np.linalg.norm(P, axis=1, keepdims=True)) @ (A / np.linalg.norm(A, axis=1, keepdims=True)).T
    weights = {w: anchor_weights(sims, w) for w in ways}
    out: dict = {w: {} for w in ways}
    net = backend.net
    for view in ("static", "gripper"):
        rgb, seg = renders.rgb(view), renders.seg(view)
        with torch.inference_mode():
            feats = torch.cat([net.features(input_tensor(rgb[i:i + batch], view)) for i in range(0, len(rgb), batch)])
            la = net.align(feats, torch.from_numpy(A))  # (N, anchors, h, w)
            lp = net.align(feats, torch.from_numpy(P))  # (N, probes, h, w)
        thr = backend.thresholds[view]
        for way, w in weights.items():
            logits = lp if w is None else torch.einsum("pa,nahw->nphw", torch.from_numpy(w), la)
            prob = F.interpolate(logits, size=rgb.shape[1:3], mode="bilinear", align_corners=False).sigmoid().numpy()
            per = {}
            for j, (obj, phrase) in enumerate(probes):
                gt = seg == SIM_PART_IDS[obj]
                scores = []
                for n in np.where(gt.sum((1, 2)) >= 10)[0]:
                    scores.append(float(iou(best_blob_mask(prob[n, j], thr), gt[n])))
                per[phrase] = float(np.mean(scores)) if scores else float("nan")
            vals = [v for v in per.values() if np.isfinite(v)]
            out[way][view] = {"macro_iou": float(np.mean(vals)) if vals else float("nan"), "phrases": per}
    return out


def format_table(result: dict) -> str:
    ways = list(result)
    lines = ["| way | static IoU | gripper IoU |", "|---|---|---|"]
    lines += [f"| {w} | {result[w]['static']['macro_iou']:.3f} | {result[w]['gripper']['macro_iou']:.3f} |"
              for w in ways]
    phrases = list(result[ways[0]]["static"]["phrases"])
    lines += ["", "| phrase (static / gripper) | " + " | ".join(ways) + " |", "|---|" + "---|" * len(ways)]
    for p in phrases:
        cells = [f"{result[w]['static']['phrases'][p]:.2f} / {result[w]['gripper']['phrases'][p]:.2f}" for w in ways]
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m segmenters.tools.grounded_unseen", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="A,B,C", help="training scenes only (D is refused)")
    ap.add_argument("--n", type=int, default=80, help="states per scene (default: the benchmark's 80)")
    ap.add_argument("--seed", type=int, default=0, help="render seed (default: the benchmark's 0)")
    ap.add_argument("--ways", default=",".join(DEFAULT_WAYS))
    ap.add_argument("--weights", default="sim", help="grounded sim checkpoint ('sim': the shipped one)")
    ap.add_argument("--out", default="", help="write the tables here as Markdown, with the command (and a .json)")
    args = ap.parse_args(argv)
    from segmenters.tools.grounded_boxmask import training_scenes

    try:
        scenes = training_scenes(args.scenes)
    except ValueError as e:
        ap.error(str(e))
    ways = [w.strip() for w in args.ways.split(",") if w.strip()]
    try:
        for w in ways:
            parse_way(w)
        from segmenters.grounded_sim import SimGroundingBackend

        backend = SimGroundingBackend(args.weights)
    except ValueError as e:
        ap.error(str(e))
    from segmenters.tools.renders import load_renders

    renders = load_renders(scenes, args.n, seed=args.seed)
    result = compare(backend, renders, ways)
    table = format_table(result)
    print(table)
    if args.out:
        from pathlib import Path

        from sim.cache import atomic_write_text

        command = "python -m segmenters.tools.grounded_unseen " + " ".join(sys.argv[1:] if argv is None else argv)
        out = Path(args.out)
        head = (f"# grounded (backend sim): aligning phrases never trained on\n\nMade by `{command.strip()}`.\n\n"
                f"Renders: {args.n} states per scene of {', '.join(scenes)} (seed {args.seed}; scene D is not used "
                f"here). Mask: the best blob of the phrase's map at the checkpoint's threshold per view; IoU on frames "
                f"with at least 10 pixels of the object, mean over the unseen phrasings (`PROBE_PHRASES`). Ways: see "
                f"`segmenters/tools/grounded_unseen.py`; `nearest1` is the segmenter's `unseen=nearest`, `raw` its "
                f"`unseen=raw`.\n\n")
        atomic_write_text(out, head + table + "\n")
        atomic_write_text(out.with_suffix(".json"), json.dumps({"command": command.strip(), "scenes": scenes,
                                                                 "n": args.n, "seed": args.seed, "result": result},
                                                                indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
