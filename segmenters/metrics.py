"""Mask-quality measures: IoU and Dice per frame, and which frames count.

A frame is *scored* for an object when its ground-truth mask has at least ``MIN_GT_PIXELS``
pixels: IoU and Dice are means over scored frames. A frame where the object is *absent* (zero
ground-truth pixels) is not scored but counted: ``false_positive_rate`` is the share of absent
frames with a non-empty prediction (an object not in view should give an empty mask). Frames
with 1 to MIN_GT_PIXELS - 1 ground-truth pixels (slivers at the image border, a block almost
hidden) count as neither.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

MIN_GT_PIXELS = 10


def iou(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Intersection over union of bool masks (..., H, W); 1.0 where both are empty."""
    inter = np.logical_and(pred, gt).sum(axis=(-2, -1))
    union = np.logical_or(pred, gt).sum(axis=(-2, -1))
    return np.where(union > 0, inter / np.maximum(union, 1), 1.0)


def dice(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Dice coefficient 2|A and B| / (|A| + |B|) of bool masks (..., H, W); 1.0 where both are empty."""
    inter = np.logical_and(pred, gt).sum(axis=(-2, -1))
    total = pred.sum(axis=(-2, -1)) + gt.sum(axis=(-2, -1))
    return np.where(total > 0, 2 * inter / np.maximum(total, 1), 1.0)


@dataclass
class MaskScores:
    """Summary of predictions against ground truth for one (object, view, group of frames)."""

    scored: int  # frames with >= MIN_GT_PIXELS ground-truth pixels
    iou: float | None  # mean IoU over scored frames (None if none)
    dice: float | None
    absent: int  # frames with no ground-truth pixel
    false_positive_rate: float | None  # share of absent frames with a non-empty prediction

    def as_dict(self) -> dict:
        return asdict(self)


def score_masks(pred: np.ndarray, gt: np.ndarray) -> tuple[MaskScores, np.ndarray]:
    """Scores of predictions (N, H, W) against ground truth (N, H, W), and the per-frame IoU
    (NaN for frames not scored)."""
    if pred.shape != gt.shape:
        raise ValueError(f"predictions {pred.shape} and ground truth {gt.shape} differ in shape")
    area = gt.sum(axis=(-2, -1))
    scored = area >= MIN_GT_PIXELS
    absent = area == 0
    per_iou = iou(pred, gt)
    per_dice = dice(pred, gt)
    n_scored, n_absent = int(scored.sum()), int(absent.sum())
    fp = pred[absent].any(axis=(-2, -1)) if n_absent else np.zeros(0, bool)
    scores = MaskScores(
        scored=n_scored,
        iou=float(per_iou[scored].mean()) if n_scored else None,
        dice=float(per_dice[scored].mean()) if n_scored else None,
        absent=n_absent,
        false_positive_rate=float(fp.mean()) if n_absent else None,
    )
    return scores, np.where(scored, per_iou, np.nan)
