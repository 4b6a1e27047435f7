"""Box-to-mask for the ``grounded`` segmenter: the ways a box becomes a mask.

A grounding model gives a box for a phrase; the segmenter's mask is made from the box by one of:

- ``fastsam``: FastSAM's box prompt (``segmenters.fastsam.FastSAMSegmenter.segment_prompt``, the
  shipped weights unless told otherwise): the candidate mask that overlaps the box best;
- ``grabcut``: OpenCV's GrabCut initialised with the box (outside: background, inside: probable
  foreground), no learned model;
- ``cluster``: two-colour k-means (CIE Lab) inside the box; the cluster that holds fewer of the
  box's border pixels is the object, no learned model;
- ``box``: the filled box (a baseline: what box-to-mask adds over the box itself).

``python -m segmenters.tools.grounded_boxmask`` compares them on the ground-truth boxes of
rendered scenes A-C (never D): IoU per object and view, and milliseconds per mask.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

BOX_MASKS: tuple[str, ...] = ("grabcut", "fastsam", "cluster", "box")
PAD = 2  # pixels the box is grown by (clipped to the image) before the in-box methods, so its border is background


def check_box(box: Sequence[float], shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """``[x1, y1, x2, y2]`` (pixels, x2 / y2 exclusive) rounded and clipped to an image of ``shape`` (H, W)."""
    b = np.asarray(box, dtype=float).reshape(-1)
    if b.shape != (4,) or not np.isfinite(b).all():
        raise ValueError(f"box must be [x1, y1, x2, y2] (pixels), got {box!r}")
    h, w = shape
    x1, y1 = int(np.clip(np.floor(b[0]), 0, w)), int(np.clip(np.floor(b[1]), 0, h))
    x2, y2 = int(np.clip(np.ceil(b[2]), 0, w)), int(np.clip(np.ceil(b[3]), 0, h))
    return x1, y1, max(x2, x1), max(y2, y1)


def mask_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """The bounding box ``(x1, y1, x2, y2)`` (x2 / y2 exclusive) of a bool mask; None if it is empty."""
    ys, xs = np.nonzero(mask)
    if not len(xs):
        return None
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


def _padded(box, shape, pad: int = PAD) -> tuple[int, int, int, int]:
    x1, y1, x2, y2 = box
    h, w = shape
    return max(x1 - pad, 0), max(y1 - pad, 0), min(x2 + pad, w), min(y2 + pad, h)


def box_fill(image: np.ndarray, box) -> np.ndarray:
    x1, y1, x2, y2 = check_box(box, image.shape[:2])
    out = np.zeros(image.shape[:2], bool)
    out[y1:y2, x1:x2] = True
    return out


def grabcut(image: np.ndarray, box, iterations: int = 5, pad: int = PAD) -> np.ndarray:
    """GrabCut (OpenCV) from the box grown by ``pad``; the filled box where GrabCut cannot run
    (a box of under 2 pixels a side, or no background left around it)."""
    import cv2

    box = check_box(box, image.shape[:2])
    x1, y1, x2, y2 = _padded(box, image.shape[:2], pad)
    h, w = image.shape[:2]
    if box[2] - box[0] < 2 or box[3] - box[1] < 2 or (x2 - x1) * (y2 - y1) >= h * w:
        return box_fill(image, box)
    mask = np.zeros((h, w), np.uint8)
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    bgr = np.ascontiguousarray(image[..., ::-1])
    cv2.setRNGSeed(0)  # GrabCut's GMMs start from k-means: seeded, so a box gives one mask
    try:
        cv2.grabCut(bgr, mask, (x1, y1, x2 - x1, y2 - y1), bgd, fgd, iterations, cv2.GC_INIT_WITH_RECT)
    except cv2.error:  # degenerate colour statistics (one colour everywhere)
        return box_fill(image, box)
    out = (mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)
    return out if out.any() else box_fill(image, box)


def cluster(image: np.ndarray, box, pad: int = PAD) -> np.ndarray:
    """Two-colour k-means (Lab) in the box grown by ``pad``; the cluster with the smaller share of the
    grown box's border pixels is kept (inside the original box)."""
    import cv2

    box = check_box(box, image.shape[:2])
    x1, y1, x2, y2 = _padded(box, image.shape[:2], pad)
    out = np.zeros(image.shape[:2], bool)
    if box[2] - box[0] < 2 or box[3] - box[1] < 2:
        return box_fill(image, box)
    crop = np.ascontiguousarray(image[y1:y2, x1:x2])
    lab = cv2.cvtColor(crop, cv2.COLOR_RGB2LAB).reshape(-1, 3).astype(np.float32)
    if np.ptp(lab, axis=0).max() < 1e-3:
        return box_fill(image, box)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
    cv2.setRNGSeed(0)
    _, labels, _ = cv2.kmeans(lab, 2, None, crit, 2, cv2.KMEANS_PP_CENTERS)
    labels = labels.reshape(crop.shape[:2])
    border = np.ones(labels.shape, bool)
    border[1:-1, 1:-1] = False
    share = [(labels[border] == k).mean() / max((labels == k).mean(), 1e-9) for k in (0, 1)]
    fg = labels == int(np.argmin(share))
    out[y1:y2, x1:x2] = fg
    bx1, by1, bx2, by2 = box
    keep = np.zeros_like(out)
    keep[by1:by2, bx1:bx2] = True
    out &= keep
    return out if out.any() else box_fill(image, box)


class BoxToMask:
    """``BoxToMask(way, fastsam_weights="sim")(image, view, box) -> bool (H, W)``; FastSAM is loaded on first use."""

    def __init__(self, way: str, fastsam_weights: str = "sim", device: str = "cpu") -> None:
        if way not in BOX_MASKS:
            raise ValueError(f"box-to-mask {way!r}; choose one of: {', '.join(BOX_MASKS)}")
        self.way, self.fastsam_weights, self.device = way, fastsam_weights, device
        self._fastsam = None

    @property
    def fastsam(self):
        if self._fastsam is None:
            from segmenters.fastsam import FastSAMSegmenter

            self._fastsam = FastSAMSegmenter(weights=self.fastsam_weights, device=self.device)
        return self._fastsam

    def identity(self) -> dict:
        out: dict = {"box_mask": self.way}
        if self.way == "fastsam":
            out["fastsam_weights_sha1"] = self.fastsam.weights_digest
            out["fastsam_imgsz"] = self.fastsam.imgsz
        return out

    def __call__(self, image: np.ndarray, view: str, box) -> np.ndarray:
        if self.way == "grabcut":
            return grabcut(image, box)
        if self.way == "cluster":
            return cluster(image, box)
        if self.way == "box":
            return box_fill(image, box)
        x1, y1, x2, y2 = check_box(box, image.shape[:2])
        if x2 <= x1 or y2 <= y1:
            return np.zeros(image.shape[:2], bool)
        return self.fastsam.segment_prompt(image, view, box=[x1, y1, x2, y2])
