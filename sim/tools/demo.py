"""python -m sim.tools.demo: render both camera views of every scene to PNGs (the sim's quick look).

For each scene it resets to one symbolic start state (the same for every scene), moves the TCP
above a block so the gripper camera sees it, and writes static_<S>.png, gripper_<S>.png,
seg_<S>.png (ground-truth parts, colour-coded) and scenes.png (all scenes side by side).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

DEMO_STATE = "led1-bulb1-slider_right-drawer_open-red_table-blue_table-pink_slider_left"


def _palette() -> np.ndarray:
    from sim.parts import PART_NAMES

    rng = np.random.default_rng(3)
    pal = rng.integers(40, 255, size=(256, 3)).astype(np.uint8)
    pal[0] = (0, 0, 0)
    fixed = {"red_block": (255, 0, 0), "blue_block": (0, 0, 255), "pink_block": (255, 0, 255), "robot": (200, 200, 200),
             "desk": (120, 80, 40), "led": (0, 255, 0), "lightbulb": (255, 255, 0)}
    for i, name in enumerate(PART_NAMES):
        if name in fixed:
            pal[i] = fixed[name]
    return pal


def render_scene(name: str, seed: int = 0) -> dict[str, np.ndarray]:
    """Both views (RGB and part segmentation) of scene ``name`` in the demo state."""
    from sim import state as S
    from sim.start_states import symbolic_scene_obs
    from sim.world import DeskWorld

    world = DeskWorld(name)
    try:
        rng = np.random.default_rng(seed)
        scene_obs = symbolic_scene_obs(world.scene, DEMO_STATE, rng)
        world.set_state(world.neutral_robot_obs, scene_obs)
        red = scene_obs[S.block_slice("red")][:3]
        for _ in range(30):
            world.step(np.array([*(red + [0.0, 0.0, 0.16]), np.pi, 0.0, np.pi / 2, 1.0]), "absolute")
        st = world.render_static(segmentation=True)
        gr = world.render_gripper(segmentation=True)
        return {"static": st["rgb"], "gripper": gr["rgb"], "seg_static": st["seg"], "seg_gripper": gr["seg"]}
    finally:
        world.close()


def scenes_figure(views: dict[str, dict[str, np.ndarray]]) -> np.ndarray:
    """One image: a row per scene with static view, gripper view (upscaled) and static segmentation."""
    import cv2

    pal = _palette()
    rows = []
    for name, v in views.items():
        grip = cv2.resize(v["gripper"], (200, 200), interpolation=cv2.INTER_NEAREST)
        seg = pal[v["seg_static"]]
        row = np.concatenate([v["static"], np.full((200, 4, 3), 255, np.uint8), grip,
                              np.full((200, 4, 3), 255, np.uint8), seg], axis=1)
        label = np.full((200, 28, 3), 255, np.uint8)
        cv2.putText(label, name, (4, 110), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 0), 2)
        rows.append(np.concatenate([label, row], axis=1))
        rows.append(np.full((4, rows[-1].shape[1], 3), 255, np.uint8))
    return np.concatenate(rows[:-1], axis=0)


def main(argv: list[str] | None = None) -> int:
    from sim.scene_spec import list_scenes, load_scene

    ap = argparse.ArgumentParser(prog="python -m sim.tools.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/demo", help="output folder (default: runs/demo)")
    ap.add_argument("--scenes", default="A,B,C,D", help="comma-separated scene names (default: A,B,C,D)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    names = [s.strip() for s in args.scenes.split(",") if s.strip()]
    for n in names:
        try:
            load_scene(n)
        except ValueError as e:
            ap.error(str(e))
    import imageio.v3 as iio
    from tqdm import tqdm

    from sim.cache import atomic_write_bytes

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pal = _palette()

    def write(path: Path, img: np.ndarray) -> None:
        atomic_write_bytes(path, iio.imwrite("<bytes>", img, extension=".png"))

    views = {}
    for name in tqdm(names, desc="rendering scenes", unit="scene"):
        v = views[name] = render_scene(name, args.seed)
        write(out / f"static_{name}.png", v["static"])
        write(out / f"gripper_{name}.png", v["gripper"])
        write(out / f"seg_{name}.png", np.concatenate([pal[v["seg_static"]]], axis=1))
    write(out / "scenes.png", scenes_figure(views))
    print(f"wrote {len(names) * 3 + 1} PNGs to {out}/ (scenes.png shows {', '.join(names)} side by side); "
          f"other scenes available: {', '.join(s for s in list_scenes() if s not in names) or 'none'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
