"""python -m sim.tools.shifts: a picture of every visual shift (sim/shifts/*.json) in the unseen scene.

    python -m sim.tools.shifts [--scene D] [--shifts all] [--out results/shifts]
    python -m sim.tools.shifts --randomizations all --scene A     # training renders' domain randomisation

One state of the scene (a seeded random reset, the robot at its neutral pose), rendered clean and \
under each shift at severities 1 and 2, both views: ``<out>/<shift>.png``
per shift and ``<out>/all.png`` with every shift's severity 2 side by side. ``--randomizations``
draws instead eight random draws of each named domain randomisation (sim/randomizations, for
training renders) in a training scene: ``<out>/randomization_<name>.png``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def state(scene: str, seed: int = 3):
    """(robot_obs, scene_obs) of the picture's state: a seeded random reset, the robot at its neutral pose."""
    from sim.start_states import random_scene_obs
    from sim.world import DeskWorld

    w = DeskWorld(scene)
    try:
        return w.neutral_robot_obs, random_scene_obs(w.scene, np.random.default_rng(seed))
    finally:
        w.close()


def views(scene: str, shift, robot_obs, scene_obs, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(static, gripper) RGB of the state under ``shift`` (through the env, as a policy sees them)."""
    from sim.env import CalvinLikeEnv

    env = CalvinLikeEnv(scene, action_mode="mixed", shift=shift)
    try:
        obs, _ = env.reset(seed=seed, options={"robot_obs": robot_obs, "scene_obs": scene_obs})
        return obs["rgb_static"], obs["rgb_gripper"]
    finally:
        env.close()


def _panel(static: np.ndarray, gripper: np.ndarray) -> np.ndarray:
    import cv2

    g = cv2.resize(gripper, (static.shape[0], static.shape[0]), interpolation=cv2.INTER_NEAREST)
    return np.concatenate([static, np.full((static.shape[0], 4, 3), 255, np.uint8), g], axis=1)


def main(argv: list[str] | None = None) -> int:
    from sim.scene_spec import list_scenes
    from sim.shift_spec import CLEAN, SEVERITIES, list_shifts, load_shift

    ap = argparse.ArgumentParser(prog="python -m sim.tools.shifts", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="D", help="scene (default: %(default)s, the unseen one)")
    ap.add_argument("--shifts", default="all", help="comma-separated shift names (default: every one)")
    ap.add_argument("--out", default="results/shifts", help="folder for the PNGs (default: %(default)s)")
    ap.add_argument("--randomizations", help="comma-separated randomisations to draw (or all) instead of the shifts")
    args = ap.parse_args(argv)
    if args.scene not in list_scenes():
        ap.error(f"--scene: unknown scene {args.scene!r}; choose one of: {', '.join(list_scenes())}")
    if args.randomizations:
        return draw_randomizations(ap, args)
    names = [n for n in list_shifts() if n != CLEAN] if args.shifts == "all" else \
        [s.strip() for s in args.shifts.split(",") if s.strip()]
    try:
        for n in names:
            load_shift(n)
    except ValueError as e:
        ap.error(str(e))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ro, so = state(args.scene)
    clean = _panel(*views(args.scene, None, ro, so))
    strongest = {}
    for n in names:
        panels = [clean] + [_panel(*views(args.scene, f"{n}:{s}", ro, so)) for s in SEVERITIES]
        strongest[n] = panels[-1]
        fig, axes = plt.subplots(1, 3, figsize=(12, 2.6))
        for ax, img, title in zip(axes, panels, ["clean", *(f"{n}:{s}" for s in SEVERITIES)]):
            ax.imshow(img)
            ax.set_title(title, fontsize=9)
            ax.axis("off")
        fig.suptitle(f"{load_shift(n).description} (scene {args.scene}; static | gripper)", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / f"{n}.png", dpi=60)
        plt.close(fig)
        print(f"wrote {out / f'{n}.png'}", file=sys.stderr)
    cols = 3
    rows = (len(strongest) + 1 + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.3 * rows), squeeze=False)
    for ax, (title, img) in zip(axes.flat, [("clean", clean), *((f"{n}:2", p) for n, p in strongest.items())]):
        ax.imshow(img)
        ax.set_title(title, fontsize=9)
    for ax in axes.flat:
        ax.axis("off")
    fig.suptitle(f"every shift at severity 2, scene {args.scene} (static | gripper)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "all.png", dpi=80)
    plt.close(fig)
    print(f"wrote {out / 'all.png'}")
    return 0


def draw_randomizations(ap, args) -> int:
    from sim.randomize import NONE, list_randomizations, load_randomization
    from sim.scene_spec import HELD_OUT_SCENES, load_scene

    if load_scene(args.scene).name in HELD_OUT_SCENES:
        ap.error(f"--scene {args.scene}: randomisations are for training renders; draw them in a training scene")
    names = ([n for n in list_randomizations() if n != NONE] if args.randomizations == "all" else
             [x.strip() for x in args.randomizations.split(",") if x.strip()])
    try:
        rands = [load_randomization(n) for n in names]
    except ValueError as e:
        ap.error(f"--randomizations: {e}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ro, so = state(args.scene)
    spec = load_scene(args.scene)
    for r in rands:
        fig, axes = plt.subplots(2, 4, figsize=(16, 4.6))
        for i, ax in enumerate(axes.flat):
            shift = r.sample(np.random.default_rng([7, i]), spec)
            ax.imshow(_panel(*views(args.scene, shift, ro, so, seed=i)))
            ax.set_title(", ".join(sorted(shift.settings)) or "(no family drawn)", fontsize=7)
            ax.axis("off")
        fig.suptitle(f"randomisation {r.name}: {r.description} (eight draws, scene {args.scene}; static | gripper)",
                     fontsize=9)
        fig.tight_layout()
        path = out / f"randomization_{r.name}.png"
        fig.savefig(path, dpi=60)
        plt.close(fig)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
