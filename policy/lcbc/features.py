"""What the learned baseline sees of an observation, in one place for training and acting: both
camera images resized (area interpolation) to the network's sizes, and robot_obs."""

from __future__ import annotations

import numpy as np


def resize_view(img: np.ndarray, size: int) -> np.ndarray:
    """An (H, W, 3) uint8 image as (size, size, 3) uint8 (area interpolation; unchanged at its own size)."""
    img = np.asarray(img)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) image, got shape {img.shape}")
    if img.shape[0] == size and img.shape[1] == size:
        return np.ascontiguousarray(img, dtype=np.uint8)
    import cv2

    return cv2.resize(np.ascontiguousarray(img, dtype=np.uint8), (size, size), interpolation=cv2.INTER_AREA)


def views(obs: dict, static_size: int, gripper_size: int) -> tuple[np.ndarray, np.ndarray]:
    """(static, gripper) uint8 images of an observation at the network's sizes."""
    return resize_view(obs["rgb_static"], static_size), resize_view(obs["rgb_gripper"], gripper_size)
