"""Rollout videos (both views side by side) and plots of a policy's per-step trace."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def side_by_side(obs: dict) -> np.ndarray:
    """The static view and the gripper view (scaled to the same height), one RGB frame."""
    import cv2

    static = obs["rgb_static"]
    h = static.shape[0]
    gripper = cv2.resize(obs["rgb_gripper"], (h, h), interpolation=cv2.INTER_NEAREST)
    return np.concatenate([static, np.full((h, 4, 3), 255, np.uint8), gripper], axis=1)


def save_video(path: Path, observations: list[dict], fps: int = 15, every: int = 2) -> None:
    """A GIF of a rollout (every ``every``-th frame), written atomically."""
    import imageio.v3 as iio

    frames = [side_by_side(o) for o in observations[::every]] or [np.zeros((8, 8, 3), np.uint8)]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from sim.cache import atomic_path

    with atomic_path(path) as tmp:
        iio.imwrite(tmp, np.stack(frames), duration=1000 * every / (fps * every), loop=0)


def save_trace_plot(path: Path, traces: list[list[dict]], row: dict) -> None:
    """Tracking score, its std against the threshold, searches, switches and action mode over time (the
    search policy), or the relative actions over time (a learned policy)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r for t in traces for r in t]
    fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    x = np.arange(len(steps))
    if steps and "score" not in steps[0]:  # a learned policy: its actions, not a search
        acts = np.array([r["action"] for r in steps])
        for k, name in enumerate(("dx", "dy", "dz")):
            ax[0].plot(x, acts[:, k], lw=1, label=name)
        ax[0].step(x, acts[:, 6], where="mid", color="k", lw=0.8, alpha=0.5, label="gripper")
        ax[0].set_ylim(-1.05, 1.05)
        ax[0].set_ylabel("relative action")
        ax[0].legend(fontsize=7, loc="upper right", ncol=4)
        for k, name in enumerate(("droll", "dpitch", "dyaw")):
            ax[1].plot(x, acts[:, 3 + k], lw=1, label=name)
        ax[1].set_ylim(-1.05, 1.05)
        ax[1].set_xlabel("step")
        ax[1].legend(fontsize=7, loc="upper right", ncol=3)
    else:
        ax[0].plot(x, [r["score"] for r in steps], label="tracking score", lw=1.2)
        ax[0].plot(x, [r.get("best", np.nan) for r in steps], ".", ms=3, label="best match of a search")
        sw = [i for i, r in enumerate(steps) if r["switched"]]
        ax[0].vlines(sw, 0, 1, colors="tab:red", lw=0.6, alpha=0.6, label="switch")
        rel = np.array([r["mode"] == "relative" for r in steps])
        ax[0].fill_between(x, 0, 1, where=rel, color="tab:green", alpha=0.12, step="mid", label="relative actions")
        ax[0].set_ylim(0, 1)
        ax[0].set_ylabel("similarity")
        ax[0].legend(fontsize=7, loc="upper right", ncol=2)
        ax[1].plot(x, [r.get("std", np.nan) for r in steps], lw=1, label="std of last two scores")
        ax[1].plot(x, [r.get("threshold", np.nan) for r in steps], "--", lw=1, label="threshold")
        ax[1].set_yscale("symlog", linthresh=1e-3)
        ax[1].set_xlabel("step")
        ax[1].legend(fontsize=7, loc="upper right")
    if len(row["tasks"]) > 1:  # a chain: how far it got
        done = f"{row['completed']} of {len(row['tasks'])} done" + (f"; {row['failure']}" if row["failure"] else "")
    else:
        done = "success" if row["success"] else f"failure: {row['failure']}"
    fig.suptitle(f"episode {row['id']}: {' -> '.join(row['tasks'])}\n({done})", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from sim.cache import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
