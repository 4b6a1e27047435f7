"""The prompt scorer's features: computed on each mask's box, the same numbers as on the whole image."""

from __future__ import annotations

import numpy as np

from segmenters.fastsam_scorer import HUE_BINS, N_FEATURES, VIEWS, mask_features


def _whole_image_features(rgb: np.ndarray, masks: np.ndarray, view: str) -> np.ndarray:
    """The features as first written: every array over the whole image."""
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
    for k, m in enumerate(masks):
        n = int(m.sum())
        if n == 0:
            continue
        px_rgb, px_s, px_v, px_h = rgbf[m], s[m], v[m], h[m]
        sat = px_s > 0.4
        hist = np.bincount(hue_bin[m][sat], minlength=HUE_BINS)[:HUE_BINS] / n
        ring = (cv2.dilate(m.astype(np.uint8), kernel) > 0) & ~m
        if ring.any():
            r_rgb, r_s, r_v = rgbf[ring].mean(0), s[ring].mean(), v[ring].mean()
            r_sat = (s[ring] > 0.4).mean()
        else:
            r_rgb, r_s, r_v, r_sat = np.zeros(3), 0.0, 0.0, 0.0
        ys, xs = yy[m], xx[m]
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


def test_box_features_equal_whole_image_features_bit_for_bit():
    import cv2

    rng = np.random.default_rng(0)
    for view, size in (("static", 200), ("gripper", 84)):
        img = rng.integers(0, 256, (size, size, 3), dtype=np.uint8)
        img = cv2.GaussianBlur(img, (5, 5), 0)
        masks = np.zeros((8, size, size), bool)
        for k in range(7):
            y, x = rng.integers(0, size, 2)
            cv2.ellipse(masks[k].view(np.uint8), (int(x), int(y)), (int(rng.integers(2, 30)), int(rng.integers(1, 20))),
                        float(rng.uniform(0, 180)), 0, 360, 1, -1)
        masks[6, :, :3] = True  # touching the border
        masks[7] = False  # empty
        masks[0, 0, 0] = True  # two blobs
        assert masks[:7].any(axis=(1, 2)).all()
        got, want = mask_features(img, masks, view), _whole_image_features(img, masks, view)
        assert got.shape == (8, N_FEATURES) and np.array_equal(got, want)
        assert not got[7].any()
