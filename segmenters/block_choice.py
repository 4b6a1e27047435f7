"""Which block a task that names no block is about (place_in_*, push_into_drawer, stack, unstack).

The policy decides once, at the first frame, from the masks a segmenter gives for each block in
both views. Rules (``RULES``):

- ``paper``: the block with the largest area in the gripper view (the authors' rule). With no
  block in the gripper view every area is 0 and the first block (red) wins, as an argmax does.
- ``gripper_then_static``: as ``paper``, but with no block in the gripper view, the largest in
  the static view.
- ``centre``: the block with the most mask weight near the point between the open fingers in
  the gripper view (a Gaussian at ``HELD_POINT``, sigma ``CENTRE_SIGMA`` of the image side);
  a held block sits there, and the block right under the camera scores next. Falls back to the
  static view's largest when the gripper view shows no block.
- ``task_aware``: ``centre`` for place_in_* and stack_block (the block is in the hand); for
  unstack_block the top block of a stack (in the static view, the upper of two blocks whose
  masks touch); for push_into_drawer the largest block on the table (static-view rows in
  ``TABLE_ROWS``). Each falls back to ``gripper_then_static``.

``HELD_POINT`` and ``TABLE_ROWS`` were measured on renders of scenes A-C (see
segmenters/README.md); the benchmark (``python -m segmenters.tools.bench``) measures how often each
rule picks the block the task is really about.
"""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np

from segmenters.base import Query, Segmenter
from sim.tasks import BLOCK_FREE_TASKS, BLOCKS, check_task

# Measured on first frames with a block in the hand (scenes A-C): the held block's centroid in the
# gripper view is at (0.72 H, 0.50 W), spread 0.01.
HELD_POINT = (0.72, 0.50)
CENTRE_SIGMA = 0.25
# Static-view rows (fractions of H) of blocks standing on the table top in scenes A-C: centroids
# 0.51 to 0.58 (shelf compartments 0.33 to 0.41, drawer 0.69 to 0.88).
TABLE_ROWS = (0.45, 0.64)
TOUCH_PIXELS = 2  # masks closer than this (static view) count as touching, for stacks


Masks = Mapping[str, np.ndarray]  # block name -> bool mask (H, W)


def block_masks(segmenter: Segmenter, image: np.ndarray, view: str, task: str, phrase: str = "",
                extras: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Mask of each block in one image, asked with the task (so task filters apply)."""
    return {b: segmenter.segment(image, view, Query(b, phrase, task), extras) for b in BLOCKS}


def _largest(masks: Masks) -> str | None:
    areas = [int(masks[b].sum()) for b in BLOCKS]
    return BLOCKS[int(np.argmax(areas))] if max(areas) > 0 else None


def _centre(masks: Masks) -> str | None:
    h, w = next(iter(masks.values())).shape
    y, x = np.mgrid[0:h, 0:w]
    weight = np.exp(-(((y / h - HELD_POINT[0]) ** 2 + (x / w - HELD_POINT[1]) ** 2) / (2 * CENTRE_SIGMA ** 2)))
    scores = [float((masks[b] * weight).sum()) for b in BLOCKS]
    return BLOCKS[int(np.argmax(scores))] if max(scores) > 0 else None


def _stack_top(masks: Masks) -> str | None:
    import cv2

    kernel = np.ones((2 * TOUCH_PIXELS + 1,) * 2, np.uint8)
    grown = {b: cv2.dilate(masks[b].astype(np.uint8), kernel) > 0 for b in BLOCKS}
    best = None
    for i, a in enumerate(BLOCKS):
        for b in BLOCKS[i + 1:]:
            if masks[a].any() and masks[b].any() and (grown[a] & masks[b]).any():
                # the upper block in the image; rows grow downward
                top = a if np.nonzero(masks[a])[0].mean() < np.nonzero(masks[b])[0].mean() else b
                area = int(masks[a].sum() + masks[b].sum())
                if best is None or area > best[1]:
                    best = (top, area)
    return best[0] if best else None


def _on_table(masks: Masks) -> str | None:
    h = next(iter(masks.values())).shape[0]
    lo, hi = int(round(TABLE_ROWS[0] * h)), int(round(TABLE_ROWS[1] * h))
    return _largest({b: masks[b] & (np.arange(h)[:, None] >= lo) & (np.arange(h)[:, None] < hi) for b in BLOCKS})


def paper(task: str, gripper: Masks, static: Masks) -> str:
    return _largest(gripper) or BLOCKS[0]


def gripper_then_static(task: str, gripper: Masks, static: Masks) -> str:
    return _largest(gripper) or _largest(static) or BLOCKS[0]


def centre(task: str, gripper: Masks, static: Masks) -> str:
    return _centre(gripper) or _largest(static) or BLOCKS[0]


def task_aware(task: str, gripper: Masks, static: Masks) -> str:
    if task in ("place_in_slider", "place_in_drawer", "stack_block"):
        pick = _centre(gripper)
    elif task == "unstack_block":
        pick = _stack_top(static)
    elif task == "push_into_drawer":
        pick = _on_table(static)
    else:
        pick = None
    return pick or gripper_then_static(task, gripper, static)


RULES: dict[str, Callable[[str, Masks, Masks], str]] = {
    "paper": paper, "gripper_then_static": gripper_then_static, "centre": centre, "task_aware": task_aware,
}
DEFAULT_RULE = "task_aware"


def check_rule(rule: str) -> str:
    if rule not in RULES:
        raise ValueError(f"unknown block-choice rule {rule!r}; choose one of: {', '.join(RULES)}")
    return rule


def choose_from_masks(rule: str, task: str, gripper: Masks, static: Masks) -> str:
    """The block (e.g. "red_block") that ``rule`` picks from per-block masks of the first frame."""
    check_rule(rule)
    if check_task(task) not in BLOCK_FREE_TASKS:
        raise ValueError(f"task {task!r} names its block; block choice is for: {', '.join(BLOCK_FREE_TASKS)}")
    return RULES[rule](task, gripper, static)


def choose_block(segmenter: Segmenter, rgb_static: np.ndarray, rgb_gripper: np.ndarray, task: str,
                 phrase: str = "", rule: str = DEFAULT_RULE, extras_static: Mapping | None = None,
                 extras_gripper: Mapping | None = None) -> str:
    """The block a block-free ``task`` is about, from its first frame (both views)."""
    check_rule(rule)
    static = block_masks(segmenter, rgb_static, "static", task, phrase, extras_static)
    gripper = block_masks(segmenter, rgb_gripper, "gripper", task, phrase, extras_gripper)
    return choose_from_masks(rule, task, gripper, static)
