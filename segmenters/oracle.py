"""``oracle``: the mask read off the simulator's ground-truth segmentation. PRIVILEGED.

A real robot has no ground-truth part ids, so the oracle is an upper bound for comparisons only;
every table labels it "oracle (privileged)". It never imports sim: the caller passes the
ground-truth part-id image of each frame as ``extras={"seg": ...}`` (the environment's
``seg_static`` / ``seg_gripper`` observations), and the part ids are the mirror
``sim.parts.PART_IDS``, the one source of the ids.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from segmenters.base import Option, Query, Requirements, Segmenter
from sim.parts import PART_IDS as SIM_PART_IDS


class OracleSegmenter(Segmenter):
    name = "oracle"
    summary = "ground-truth mask from the simulator's part-id image (privileged upper bound)"
    options = (
        Option("dilate", int, 0, "grow the mask by this many pixels (0: the exact ground truth)"),
    )
    requirements = Requirements(device="cpu", inputs=("seg",), privileged=True)

    def __init__(self, **options) -> None:
        super().__init__(**options)
        if self.settings["dilate"] < 0:
            raise ValueError(f"oracle: option dilate={self.settings['dilate']} must be >= 0")

    def _segment(self, image: np.ndarray, view: str, query: Query, extras: Mapping[str, np.ndarray]) -> np.ndarray:
        return self._mask(extras["seg"], query)

    def _segment_batch(self, images: np.ndarray, view: str, query: Query,
                       extras: Mapping[str, np.ndarray]) -> np.ndarray:
        return self._mask(extras["seg"], query)

    def _mask(self, seg: np.ndarray, query: Query) -> np.ndarray:
        if not np.issubdtype(seg.dtype, np.integer):
            raise ValueError(f"extras['seg'] must hold integer part ids, got dtype {seg.dtype}")
        mask = seg == SIM_PART_IDS[query.object]
        k = self.settings["dilate"]
        if k and mask.any():
            import cv2

            kernel = np.ones((2 * k + 1, 2 * k + 1), np.uint8)
            flat = mask.reshape(-1, *mask.shape[-2:]).astype(np.uint8)
            mask = np.stack([cv2.dilate(m, kernel) > 0 for m in flat]).reshape(mask.shape)
        return mask
