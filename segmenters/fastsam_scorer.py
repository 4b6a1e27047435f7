"""The language prompt of ``fastsam``: which of FastSAM's class-agnostic masks a phrase means.

FastSAM scores its masks against a text with CLIP; CLIP's weights cannot be had here, so this is
a small stand-in trained on scenes A, B, C. Each candidate mask becomes a feature vector (colour
statistics of its pixels in RGB and HSV, of the ring of pixels around it, its area, box, shape,
position in the image, and the view); a tiny MLP maps it into the space of lang's sentence
embeddings (all-MiniLM-L6-v2, 384-d, unit length). The text side stays frozen: a phrase is its
sentence embedding. A mask's logits are ``scale * cos(image embedding, text embedding)`` over the
nine objects' phrases and one learned "nothing of interest" vector; the softmax gives, per mask,
the probability that it is each object. ``segment`` keeps the mask that is most probably the
query's object, and nothing when no mask reaches the threshold calibrated on held-out A-C renders
(the object is out of view).

Pure numpy at inference (the weights are a JSON file, ``<weights stem>.scorer.json``); torch and
lang are used only by ``train_scorer``. Features need OpenCV.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from segmenters.base import VIEWS
from sim.tasks import OBJECTS

FORMAT = 1
NULL = "none"  # the class of masks that are none of the objects (drawer front, slider door, stray blobs)
CLASSES: tuple[str, ...] = (*OBJECTS, NULL)

# The canonical phrase of each object (what ``segment`` prompts with) and paraphrases used in training.
PHRASES: dict[str, tuple[str, ...]] = {
    "red_block": ("the red block", "red block", "the red cube", "a red block"),
    "blue_block": ("the blue block", "blue block", "the blue cube", "a blue block"),
    "pink_block": ("the pink block", "pink block", "the pink cube", "a pink block"),
    "drawer_handle": ("the drawer handle", "the handle of the drawer", "drawer handle", "the drawer's grip"),
    "slider_handle": ("the slider handle", "the handle of the sliding door", "slider handle",
                      "the sliding door's grip"),
    "button": ("the button", "the push button", "button", "the white button"),
    "switch": ("the switch", "the light switch", "switch", "the lever of the lightbulb"),
    "led": ("the led", "the LED light", "led", "the small lamp"),
    "lightbulb": ("the lightbulb", "the light bulb", "lightbulb", "the lamp"),
}
N_FEATURES = 52
HUE_BINS = 12


# --------------------------------------------------------------------------- features
def mask_features(rgb: np.ndarray, masks: np.ndarray, view: str) -> np.ndarray:
    """Feature vectors (K, N_FEATURES) float32 of bool masks (K, H, W) on one RGB uint8 image."""
    import cv2

    if view not in VIEWS:
        raise ValueError(f"unknown view {view!r}; choose one of: {', '.join(VIEWS)}")
    H, W = rgb.shape[:2]
    out = np.zeros((len(masks), N_FEATURES), np.float32)
    if not len(masks):
        return out
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV).astype(np.float32)
    h = hsv[..., 0] * (2 * np.pi / 180.0)
    s = hsv[..., 1] / 255.0
    v = hsv[..., 2] / 255.0
    rgbf = rgb.astype(np.float32) / 255.0
    hue_bin = np.minimum((hsv[..., 0] / 180.0 * HUE_BINS).astype(int), HUE_BINS - 1)
    ring_px = max(2, round(0.02 * max(H, W)))
    kernel = np.ones((2 * ring_px + 1, 2 * ring_px + 1), np.uint8)
    yy, xx = np.mgrid[0:H, 0:W]
    view_hot = [1.0, 0.0] if view == "static" else [0.0, 1.0]
    for k, m_full in enumerate(masks):
        n = int(m_full.sum())
        if n == 0:
            continue
        # everything below reads the mask's box grown by the ring (and one pixel): the same pixels in the
        # same order as the whole image, so the features are the same numbers, at a fraction of the cost
        rows, cols = np.flatnonzero(m_full.any(1)), np.flatnonzero(m_full.any(0))
        r0, r1 = max(0, rows[0] - ring_px - 1), min(H, rows[-1] + ring_px + 2)
        c0, c1 = max(0, cols[0] - ring_px - 1), min(W, cols[-1] + ring_px + 2)
        m = m_full[r0:r1, c0:c1]
        cr_rgb, cr_s, cr_v, cr_h, cr_bin = (a[r0:r1, c0:c1] for a in (rgbf, s, v, h, hue_bin))
        px_rgb, px_s, px_v, px_h = cr_rgb[m], cr_s[m], cr_v[m], cr_h[m]
        sat = px_s > 0.4
        hist = np.bincount(cr_bin[m][sat], minlength=HUE_BINS)[:HUE_BINS] / n
        ring = (cv2.dilate(m.astype(np.uint8), kernel) > 0) & ~m
        if ring.any():
            r_rgb, r_s, r_v = cr_rgb[ring].mean(0), cr_s[ring].mean(), cr_v[ring].mean()
            r_sat = (cr_s[ring] > 0.4).mean()
        else:
            r_rgb, r_s, r_v, r_sat = np.zeros(3), 0.0, 0.0, 0.0
        ys, xs = yy[r0:r1, c0:c1][m], xx[r0:r1, c0:c1][m]
        x0, x1, y0, y1 = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
        bw, bh = (x1 - x0) / W, (y1 - y0) / H
        cx, cy = xs.mean() / W, ys.mean() / H
        cov = np.cov(np.stack([xs / W, ys / H])) if n > 1 else np.zeros((2, 2))
        ev = np.linalg.eigvalsh(cov + 1e-8 * np.eye(2))
        theta = 0.5 * np.arctan2(2 * cov[0, 1], cov[0, 0] - cov[1, 1])
        area = n / (H * W)
        border = float(x0 == 0 or y0 == 0 or x1 == W or y1 == H)
        out[k] = np.concatenate([
            px_rgb.mean(0), px_rgb.std(0),
            [np.mean(np.cos(px_h) * px_s), np.mean(np.sin(px_h) * px_s)],
            [px_s.mean(), px_v.mean(), px_s.std(), px_v.std()],
            [sat.mean(), ((px_v > 0.8) & (px_s < 0.2)).mean(), (px_v < 0.25).mean()],
            hist,
            r_rgb, [r_s, r_v], [r_sat],
            [area, np.sqrt(area), np.log10(area + 1e-6) / 6.0],
            [x0 / W, y0 / H, x1 / W, y1 / H], [bw, bh], [np.log(bh / bw)], [n / ((x1 - x0) * (y1 - y0))],
            [cx, cy],
            [0.5 * np.log(ev[1] / ev[0])], [np.cos(2 * theta), np.sin(2 * theta)],
            [border], view_hot,
        ])
    return out


# ----------------------------------------------------------------------------- scorer
@dataclass
class PromptScorer:
    """Mask features -> probabilities over CLASSES (the objects and NULL), through text space."""

    mean: np.ndarray  # (F,) feature standardisation
    std: np.ndarray
    layers: list[tuple[np.ndarray, np.ndarray]]  # MLP (W, b); ReLU between, the last maps into text space
    text: np.ndarray  # (len(OBJECTS), D) the objects' canonical phrase embeddings (unit rows)
    null: np.ndarray  # (D,) the learned "none of them" direction (unit)
    scale: float  # logit scale (CLIP's temperature)
    thresholds: dict[str, float]  # per view: least probability of a kept mask (calibrated)
    imgsz: dict[str, int]  # per view: the calibrated inference size for the weights in meta["weights_sha1"]
    encoder: str  # lang encoder identity of the text embeddings
    meta: dict
    source: str = "<memory>"
    digest: str = ""

    def embed(self, feats: np.ndarray) -> np.ndarray:
        """Unit image embeddings (K, D) of features (K, F)."""
        x = (np.asarray(feats, np.float32) - self.mean) / self.std
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = np.maximum(x, 0.0)
        return x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-12)

    def probabilities(self, feats: np.ndarray, text: np.ndarray | None = None) -> np.ndarray:
        """(K, len(CLASSES)) softmax over the objects' phrases (or ``text`` rows instead) and NULL."""
        t = self.text if text is None else text
        logits = self.scale * self.embed(feats) @ np.vstack([t, self.null[None]]).T
        logits -= logits.max(axis=1, keepdims=True)
        e = np.exp(logits)
        return e / e.sum(axis=1, keepdims=True)

    def phrase_weights(self, phrase_embedding: np.ndarray) -> np.ndarray:
        """How much a free phrase means each object: softmax of the scaled cosine to their phrases."""
        z = self.scale * (self.text @ np.asarray(phrase_embedding, np.float32))
        e = np.exp(z - z.max())
        return e / e.sum()

    # ------------------------------------------------------------------- files
    def to_dict(self) -> dict:
        r = lambda a: np.round(np.asarray(a, np.float64), 6).tolist()  # noqa: E731
        return {"format": FORMAT, "classes": list(CLASSES), "phrases": {o: PHRASES[o][0] for o in OBJECTS},
                "n_features": N_FEATURES, "mean": r(self.mean), "std": r(self.std),
                "layers": [{"w": r(w), "b": r(b)} for w, b in self.layers], "text": r(self.text),
                "null": r(self.null), "scale": float(self.scale), "thresholds": self.thresholds, "imgsz": self.imgsz,
                "encoder": self.encoder, "meta": self.meta}

    def save(self, path: str | Path) -> None:
        """Write the JSON atomically (training code only: it uses the simulator's file helper)."""
        from sim.cache import atomic_write_text

        atomic_write_text(Path(path), json.dumps(self.to_dict(), separators=(",", ":")))

    @staticmethod
    def load(path: str | Path) -> "PromptScorer":
        path = Path(path)
        expected = "a prompt-scorer JSON written by python -m segmenters.tools.fastsam_train"
        if not path.is_file():
            raise ValueError(f"fastsam prompt scorer {str(path)!r} does not exist; expected {expected}")
        text = path.read_bytes()
        try:
            d = json.loads(text)
            if d.get("format") != FORMAT or tuple(d["classes"]) != CLASSES or d["n_features"] != N_FEATURES:
                raise ValueError(f"format {d.get('format')}, classes {d.get('classes')}, "
                                 f"{d.get('n_features')} features; this code reads format {FORMAT}, "
                                 f"classes {list(CLASSES)}, {N_FEATURES} features")
            a = lambda v: np.asarray(v, np.float32)  # noqa: E731
            return PromptScorer(mean=a(d["mean"]), std=a(d["std"]),
                                layers=[(a(L["w"]), a(L["b"])) for L in d["layers"]], text=a(d["text"]),
                                null=a(d["null"]), scale=float(d["scale"]),
                                thresholds={v: float(d["thresholds"][v]) for v in VIEWS},
                                imgsz={v: int(z) for v, z in d.get("imgsz", {}).items()},
                                encoder=str(d["encoder"]), meta=dict(d.get("meta", {})), source=str(path),
                                digest=hashlib.sha1(text).hexdigest()[:12])
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(f"fastsam prompt scorer {str(path)!r} is not readable ({type(e).__name__}: {e}); "
                             f"expected {expected}") from e


# ---------------------------------------------------------------------------- training
def phrase_embeddings(encoder: str = "minilm") -> tuple[np.ndarray, np.ndarray, str]:
    """(canonical (9, D), paraphrases (9, P, D), encoder identity) from lang's sentence encoder."""
    from lang.encoders import load_encoder

    enc = load_encoder(encoder)
    n_para = min(len(p) for p in PHRASES.values())
    flat = [PHRASES[o][j] for o in OBJECTS for j in range(n_para)]
    emb = enc.encode(flat).reshape(len(OBJECTS), n_para, -1)
    return emb[:, 0].copy(), emb, enc.identity


def train_scorer(feats: np.ndarray, labels: np.ndarray, *, encoder: str = "minilm", hidden: int = 64,
                 epochs: int = 300, seed: int = 0, progress: bool = True) -> PromptScorer:
    """Fit the MLP on features (N, F) with labels (N,) indexing CLASSES; thresholds are set later
    (``calibrate``). Each step pairs the masks with one random paraphrase per object, so that the
    image side learns the objects' region of text space rather than one sentence."""
    import torch
    from tqdm import tqdm

    torch.manual_seed(seed)
    canon, para, enc_id = phrase_embeddings(encoder)
    x = np.asarray(feats, np.float32)
    y = np.asarray(labels, np.int64)
    if len(x) == 0:
        raise ValueError("no training masks for the prompt scorer (no ground truth in the renders?)")
    mean, std = x.mean(0), x.std(0) + 1e-3
    X = torch.from_numpy((x - mean) / std)
    Y = torch.from_numpy(y)
    D = para.shape[-1]
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, hidden),
                              torch.nn.ReLU(), torch.nn.Linear(hidden, D))
    null = torch.nn.Parameter(torch.randn(D) / np.sqrt(D))
    log_scale = torch.nn.Parameter(torch.tensor(np.log(20.0), dtype=torch.float32))
    P = torch.from_numpy(para)  # (9, P, D)
    counts = np.bincount(y, minlength=len(CLASSES)).astype(np.float32)
    weight = torch.from_numpy(np.where(counts > 0, counts.sum() / np.maximum(counts, 1) / len(CLASSES), 0.0)
                              .astype(np.float32))
    opt = torch.optim.Adam([*net.parameters(), null, log_scale], lr=3e-3, weight_decay=1e-5)
    gen = torch.Generator().manual_seed(seed)
    batch = 512
    bar = tqdm(range(epochs), desc="prompt scorer", disable=not progress, leave=False)
    for _ in bar:
        perm = torch.randperm(len(X), generator=gen)
        for i in range(0, len(X), batch):
            idx = perm[i:i + batch]
            pick = torch.randint(P.shape[1], (P.shape[0],), generator=gen)
            text = P[torch.arange(P.shape[0]), pick]
            classes = torch.nn.functional.normalize(torch.vstack([text, null[None]]), dim=1)
            emb = torch.nn.functional.normalize(net(X[idx] + 0.05 * torch.randn(len(idx), X.shape[1], generator=gen)),
                                                dim=1)
            logits = log_scale.clamp(max=np.log(100.0)).exp() * emb @ classes.T
            loss = torch.nn.functional.cross_entropy(logits, Y[idx], weight=weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
        bar.set_postfix(loss=f"{loss.item():.3f}")
    lin = [m for m in net if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        layers = [(m.weight.T.numpy().copy(), m.bias.numpy().copy()) for m in lin]
        nul = torch.nn.functional.normalize(null, dim=0).numpy().copy()
        scale = float(log_scale.clamp(max=np.log(100.0)).exp())
    return PromptScorer(mean=mean, std=std, layers=layers, text=canon, null=nul, scale=scale,
                        thresholds={v: 0.5 for v in VIEWS}, imgsz={}, encoder=enc_id,
                        meta={"encoder_name": encoder, "train_masks": int(len(x)),
                              "class_counts": dict(zip(CLASSES, counts.astype(int).tolist())),
                              "hidden": hidden, "epochs": epochs, "seed": seed})


def choose(probs: np.ndarray, masks: np.ndarray, cls: int, threshold: float) -> np.ndarray:
    """The most probable mask of class ``cls`` among candidates (K, H, W) with probabilities (K, C),
    or all False when none reaches ``threshold``. (Adding the other masks whose top class is the
    object scored the same on A-C validation renders, so one mask is kept.)"""
    if not len(masks):
        return np.zeros(masks.shape[1:] if masks.ndim == 3 else (0, 0), bool)
    best = int(np.argmax(probs[:, cls]))
    return masks[best].copy() if probs[best, cls] >= threshold else np.zeros(masks.shape[1:], bool)


_GRID = tuple(float(t) for t in np.round(np.concatenate([np.linspace(0.05, 0.95, 19), [0.97, 0.99]]), 3))


def calibrate(scorer: PromptScorer, frames: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray]]) -> dict:
    """Set ``scorer.thresholds`` of the views in ``frames`` to maximise the frame score on held-out
    frames: the mean over (frame, object) of the IoU where the object is in view (>= 10 px) and of
    [mask empty] where it is absent (frames with 1-9 px count as neither). ``frames``: (view,
    candidate masks (K, H, W), their features (K, F), part-id image (H, W)). Returns, per view: the
    threshold, its frame score, and per object the mean IoU (in view) and the false-positive rate
    (absent) there."""
    from segmenters.metrics import MIN_GT_PIXELS, iou
    from sim.parts import PART_IDS as SIM_PART_IDS

    rows: dict[str, list] = {}  # view -> (object, best probability, IoU of the best mask, present)
    for view, masks, feats, seg in frames:
        probs = scorer.probabilities(feats) if len(masks) else None
        for c, obj in enumerate(OBJECTS):
            gt = seg == SIM_PART_IDS[obj]
            area = int(gt.sum())
            if 0 < area < MIN_GT_PIXELS:
                continue
            p, v = 0.0, 0.0
            if probs is not None:
                best = int(np.argmax(probs[:, c]))
                p, v = float(probs[best, c]), float(iou(masks[best], gt))
            rows.setdefault(view, []).append((obj, p, v, area > 0))
    result = {}
    for view, rs in rows.items():
        obj, p, v, present = (np.array(x) for x in zip(*rs))
        score = lambda t: np.where(p >= t, np.where(present, v, 0.0), np.where(present, 0.0, 1.0))  # noqa: E731
        table = {t: float(score(t).mean()) for t in _GRID}
        t = max(table, key=table.get)
        scorer.thresholds[view] = t
        kept = p >= t
        per_object = {}
        for o in OBJECTS:
            sel, absent = (obj == o) & present, (obj == o) & ~present
            per_object[o] = {"in_view": int(sel.sum()), "iou": float(np.where(kept, v, 0.0)[sel].mean()) if sel.any()
                             else None, "absent": int(absent.sum()),
                             "false_positive_rate": float(kept[absent].mean()) if absent.any() else None}
        result[view] = {"threshold": t, "frame_score": table[t], "frames": len(rs), "objects": per_object}
    return result
