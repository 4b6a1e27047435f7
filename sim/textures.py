"""Procedural wood textures, written once to the cache as PNGs (no downloaded assets)."""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import numpy as np

from sim.cache import atomic_write_bytes, cache_dir
from sim.scene_spec import Texture

SIZE = 128


def wood_image(tex: Texture, size: int = SIZE) -> np.ndarray:
    """An (size, size, 3) uint8 wood pattern: growth rings bent by low-frequency noise, plus fine grain."""
    rng = np.random.default_rng(tex.seed)
    y, x = np.mgrid[0:size, 0:size] / size
    # low-frequency noise from a few random sinusoids
    warp = sum(rng.uniform(0.02, 0.06)
               * np.sin(2 * np.pi * (rng.uniform(0.5, 2) * x + rng.uniform(0.5, 3) * y) + rng.uniform(0, 6.3))
               for _ in range(4))
    cx, cy = rng.uniform(-1.5, -0.5), rng.uniform(0.2, 0.8)
    radius = np.sqrt(((x - cx) * 0.35) ** 2 + (y - cy) ** 2) + warp
    rings = 0.5 + 0.5 * np.sin(2 * np.pi * tex.rings * radius)
    rings = rings ** 3
    grain = rng.normal(0.0, 1.0, size=(size, 1)) * 0.15 + rng.normal(0.0, 0.05, size=(size, size))
    t = np.clip(0.75 * rings + grain, 0.0, 1.0)[..., None]
    rgb = (1 - t) * np.array(tex.base) + t * np.array(tex.grain)
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def texture_file(tex: Texture) -> Path:
    """Path of the cached PNG for ``tex``, made on first use."""
    import imageio.v3 as iio

    key = hashlib.sha1(repr((tex, SIZE)).encode()).hexdigest()[:12]
    path = cache_dir() / "textures" / f"wood_{key}.png"
    if not path.exists():
        buf = io.BytesIO()
        iio.imwrite(buf, wood_image(tex), extension=".png")
        atomic_write_bytes(path, buf.getvalue())
    return path


def checker_file(squares: int = 40, size: int = 256) -> Path:
    """A light grey / white checkerboard for the floor, as in CALVIN's renders."""
    import imageio.v3 as iio

    path = cache_dir() / "textures" / f"checker_{squares}_{size}.png"
    if not path.exists():
        y, x = np.mgrid[0:size, 0:size] * squares // size
        img = np.where(((x + y) % 2 == 0)[..., None], 235, 200).astype(np.uint8).repeat(3, axis=2)
        buf = io.BytesIO()
        iio.imwrite(buf, img, extension=".png")
        atomic_write_bytes(path, buf.getvalue())
    return path
