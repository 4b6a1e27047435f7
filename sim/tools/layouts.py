"""python -m sim.tools.layouts: new desk layouts drawn within the ranges scenes A-D span, as scene files.

    python -m sim.tools.layouts [--n 5] [--seed 0] [--out sim/layouts] [--picture results/shifts/layouts.png]

A layout shift: scene k (``L1`` ... ``Ln``) gets new x positions of the button, switch, slider and
drawer, a new slider range, a block-size permutation and new woods, each drawn (seeded by
``[seed, k]``) from what A-D span, keeping the couplings A-D show: the switch sits at one end of
the shelf (x -0.32 or 0.30) and the slider towards the other (x in -0.10..-0.06 when the switch
is right, 0.06..0.088 when it is left); the button is at least 0.2 m from the switch (as in C);
the reset box on the table keeps at least 0.12 m from the
button, and the two symbolic-reset slots lie in it 0.18 m apart. The block-size permutations A-D
do not use come first. Files are checked by loading them (sim.scene_spec) and building the world.

Use one as the live scene: ``python -m policy.eval --scene sim/layouts/L1.json``, or put the folder
on ``$SIM_SCENE_PATH`` and say ``--scene L1``. No layout is used for any choice.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np
from sim.defaults import BLOCK_COLORS

SIZES = ("small", "middle", "big")
COLORS = BLOCK_COLORS
TABLE_X = (-0.22, 0.32)  # where A-D's reset boxes lie
BOX_WIDTH = (0.32, 0.42)
BUTTON_CLEARANCE = 0.12
SWITCH_CLEARANCE = 0.2  # the least |button_x - switch_x| of A-D (scene C)


def _spans() -> dict:
    """Per field, the range (or set) A-D take."""
    from sim.scene_spec import load_scene

    scenes = [load_scene(s) for s in "ABCD"]
    out = {k: (min(getattr(s, k) for s in scenes), max(getattr(s, k) for s in scenes))
           for k in ("button_x", "drawer_x", "slider_range", "drawer_range")}
    out["used_sizes"] = {tuple(s.block_sizes[c] for c in COLORS) for s in scenes}
    out["desk_base"] = np.array([s.desk_texture.base for s in scenes])
    return out


def _box(button_x: float) -> tuple[float, float]:
    lo, hi = TABLE_X
    if button_x < 0:
        lo = max(lo, button_x + BUTTON_CLEARANCE)
    else:
        hi = min(hi, button_x - BUTTON_CLEARANCE)
    hi = min(hi, lo + BOX_WIDTH[1])
    if hi - lo < BOX_WIDTH[0]:
        raise ValueError(f"no reset box of at least {BOX_WIDTH[0]} m beside a button at x {button_x:.2f}")
    return round(lo, 3), round(hi, 3)


def layout(k: int, seed: int, spans: dict) -> dict:
    rng = np.random.default_rng([seed, k])
    perms = sorted(itertools.permutations(SIZES))
    fresh = [p for p in perms if p not in spans["used_sizes"]]
    order = fresh + [p for p in perms if p in spans["used_sizes"]]
    sizes = order[(k - 1) % len(order)]
    switch_x = 0.30 if rng.random() < 0.5 else -0.32
    for _ in range(1000):  # a button away from the switch (>= 0.2 m, as in C) that leaves room for a reset box
        button_x = round(float(rng.uniform(*spans["button_x"])), 3)
        if abs(button_x - switch_x) < SWITCH_CLEARANCE:
            continue
        try:
            box = _box(button_x)
            break
        except ValueError:
            continue
    else:
        raise RuntimeError(f"layout {k}: no button position fits")
    slider_x = round(float(rng.uniform(-0.10, -0.06) if switch_x > 0 else rng.uniform(0.06, 0.088)), 3)
    base = spans["desk_base"][rng.integers(len(spans["desk_base"]))] * rng.uniform(0.85, 1.15)
    base = np.clip(base, 0.05, 0.9)
    slot = round(box[0] + 0.05, 3)
    return {
        "name": f"L{k}",
        "description": f"generated layout {k} (python -m sim.tools.layouts --seed {seed}): positions, sizes and woods "
                       f"drawn within what A-D span",
        "button_x": button_x, "switch_x": switch_x, "slider_x": slider_x,
        "drawer_x": round(float(rng.uniform(*spans["drawer_x"])), 3),
        "slider_range": round(float(rng.uniform(*spans["slider_range"])), 3),
        "drawer_range": round(float(rng.uniform(*spans["drawer_range"])), 3),
        "block_sizes": dict(zip(COLORS, sizes)),
        "desk_texture": {"base": [round(float(v), 3) for v in base], "grain": [round(float(v) * 0.65, 3) for v in base],
                         "rings": int(rng.integers(12, 31)), "seed": 100 + k},
        "table_box": {"x": list(box), "y": [-0.17, -0.09]},
        "table_slots": [[slot, -0.12], [round(slot + 0.18, 3), -0.12]],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.tools.layouts", description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=5, help="layouts (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="seed (default: %(default)s)")
    ap.add_argument("--out", default="sim/layouts", help="folder of the scene files (default: %(default)s)")
    ap.add_argument("--picture", default="results/shifts/layouts.png", help="static views of them ('' for none)")
    args = ap.parse_args(argv)
    if args.n < 1:
        ap.error(f"--n must be >= 1, got {args.n}")
    from sim.cache import atomic_write_text
    from sim.scene_spec import load_scene
    from sim.world import DeskWorld

    spans = _spans()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    images = []
    for k in range(1, args.n + 1):
        d = layout(k, args.seed, spans)
        path = out / f"{d['name']}.json"
        atomic_write_text(path, json.dumps(d, indent=2) + "\n")
        w = DeskWorld(load_scene(path))  # checks the file and builds the world
        try:
            from sim.start_states import random_scene_obs

            w.set_state(w.neutral_robot_obs, random_scene_obs(w.scene, np.random.default_rng([args.seed, k])))
            images.append((d["name"], w.render_static()["rgb"]))
        finally:
            w.close()
        print(f"wrote {path}", file=sys.stderr)
    if args.picture:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(images), figsize=(2.4 * len(images), 2.6), squeeze=False)
        for ax, (name, img) in zip(axes[0], images):
            ax.imshow(img)
            ax.set_title(name, fontsize=9)
            ax.axis("off")
        fig.tight_layout()
        Path(args.picture).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.picture, dpi=70)
        plt.close(fig)
        print(f"wrote {args.picture}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
