"""python -m policy.tools.train_lcbc: train the learned baseline (language-conditioned behaviour cloning).

    python -m policy.tools.train_lcbc --scenes A,B,C                         # the shipped weights' recipe
    python -m policy.tools.train_lcbc --scenes A,B --val-scene C --out runs/lcbc/AB   # a validation fold
    python -m policy.tools.train_lcbc --fold C --out runs/lcbc/foldC        # the same: A,B with C held out
    python -m policy.tools.train_lcbc --scenes A,B,C --config chunk=1,steps=5000 --ship policy/weights/lcbc.pt

It trains on the annotated windows of the data set's training split in ``--scenes`` (held-out
scenes, D by its name, are refused), conditioned on the sentence embedding of each window's task's
train phrasings. The run folder (``--out``) holds checkpoint.pt (saved every ``--save-every`` steps
and at the end, atomically; a rerun with the same settings resumes from it, exactly: the sampler's
and torch's random states are in it), weights.pt (what ``policy.eval --policy lcbc --weights``
loads), history.json, curve.png and report.json. ``--val-scene`` adds the masked L1 of a scene the
model does not train on, every ``--eval-every`` steps.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from policy.lcbc.config import FORMAT
from sim.defaults import DEFAULT_DATA

VAL_SAMPLES = 1024


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.train_lcbc", description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=DEFAULT_DATA)
    ap.add_argument("--scenes", default="A,B,C", help="training scenes (default A,B,C; D is refused)")
    ap.add_argument("--fold", help="a validation fold: train on --scenes but this one, which becomes --val-scene")
    ap.add_argument("--val-scene", help="a training-split scene left out of --scenes, scored every --eval-every steps")
    ap.add_argument("--config", default="", help="LCBCConfig options, e.g. chunk=1,static_size=96,steps=5000")
    ap.add_argument("--out", help="run folder (default runs/lcbc/<scenes>-<config>)")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (default 1: beside other work, torch at 2 threads on these 2 cores ran a "
                         "small network's step about 100x slower than at 1; give 2 on an idle machine)")
    ap.add_argument("--eval-every", type=int, default=500)
    ap.add_argument("--save-every", type=int, default=500)
    ap.add_argument("--ship", help="copy the final weights here (and a .json report beside them)")
    return ap.parse_args(argv)


def _fail(msg: str) -> int:
    print(f"python -m policy.tools.train_lcbc: error: {msg}", file=sys.stderr)
    return 2


def lr_at(step: int, cfg) -> float:
    """Linear warm-up over the first 2 % of steps, then cosine decay to 5 % of lr."""
    warm = max(1, cfg.steps // 50)
    if step < warm:
        return cfg.lr * (step + 1) / warm
    p = (step - warm) / max(1, cfg.steps - warm)
    return cfg.lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(1.0, p))))


def to_tensors(b: dict, obs_mean, obs_std, shift: int, rng: np.random.Generator | None):
    """A batch's arrays as the network's tensors; with ``rng``, random-shift augmentation of both views."""
    import torch

    def img(x):
        x = torch.from_numpy(np.ascontiguousarray(x)).permute(0, 3, 1, 2).float().div_(255.0)
        if rng is None or shift <= 0:
            return x
        n, _, h, w = x.shape
        pad = torch.nn.functional.pad(x, (shift,) * 4, mode="replicate")
        dx, dy = rng.integers(0, 2 * shift + 1, n), rng.integers(0, 2 * shift + 1, n)
        return torch.stack([pad[i, :, dy[i]:dy[i] + h, dx[i]:dx[i] + w] for i in range(n)])

    obs = torch.from_numpy((b["robot_obs"] - obs_mean) / obs_std).float()
    return img(b["static"]), img(b["gripper"]), obs, torch.from_numpy(b["lang"]).float()


def loss_of(net, b: dict, obs_mean, obs_std, cfg, rng) -> tuple:
    """(loss, masked L1 of the six continuous dims, gripper accuracy) of one batch; the loss is that L1
    (or with a mixture head its negative log-likelihood) plus the gripper's weighted BCE."""
    import torch
    from torch.nn import functional as F

    from policy.lcbc.model import mixture_nll, most_probable

    s, g, o, lang = to_tensors(b, obs_mean, obs_std, cfg.shift, rng)
    act = torch.from_numpy(b["actions"]).float()
    mask = torch.from_numpy(b["mask"]).float()
    if cfg.mixtures:  # one pass gives the mixture for the loss and the mean the policy acts on for the L1
        means, log_std, logits, grip = net.mixture(s, g, o, lang)
        cont = most_probable(means, logits)
    else:
        cont, grip = net(s, g, o, lang)
    l1 = ((cont - act[..., :6]).abs().mean(-1) * mask).sum() / mask.sum()
    fit = mixture_nll(means, log_std, logits, act[..., :6], mask) if cfg.mixtures else l1
    target = (act[..., 6] > 0).float()
    bce = (F.binary_cross_entropy_with_logits(grip, target, reduction="none") * mask).sum() / mask.sum()
    acc = (((grip > 0).float() == target).float() * mask).sum() / mask.sum()
    return fit + cfg.gripper_weight * bce, float(l1), float(acc)


def data_identity(data_root) -> dict:
    from policy.index import split_identity

    return split_identity(Path(data_root) / "training")


def save_torch(obj, path: Path) -> None:
    """torch.save through a buffer, written atomically: the same object gives the same bytes (saved to a path,
    torch names its archive after the file, here a temporary one, so every save differed)."""
    import io

    import torch

    from sim.cache import atomic_write_bytes

    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write_bytes(path, buf.getvalue())


def ship_weights(out: Path, ship: Path) -> None:
    """Copy a run's weights, report and curve to ``ship`` (and its .json and .png)."""
    from sim.cache import atomic_write_bytes

    atomic_write_bytes(ship, (out / "weights.pt").read_bytes())
    atomic_write_bytes(ship.with_suffix(".json"), (out / "report.json").read_bytes())
    atomic_write_bytes(ship.with_suffix(".png"), (out / "curve.png").read_bytes())


def main(argv=None) -> int:
    args = parse_args(argv)
    from policy.lcbc.config import LCBCConfig
    from sim.scene_spec import training_scenes

    try:
        cfg = LCBCConfig.parse(args.config)
        scenes = training_scenes(args.scenes)
        if args.fold:
            if args.val_scene:
                raise ValueError("give --fold or --val-scene, not both")
            args.val_scene = training_scenes([args.fold])[0]
            if args.val_scene not in scenes:
                raise ValueError(f"--fold {args.fold} is not one of --scenes {','.join(scenes)}")
            scenes = [x for x in scenes if x != args.val_scene]
        val = training_scenes([args.val_scene])[0] if args.val_scene else None
    except ValueError as e:
        return _fail(str(e))
    if val in scenes:
        return _fail(f"--val-scene {val} is one of --scenes {','.join(scenes)}: "
                     "a validation scene is one not trained on")
    for name in ("threads", "eval_every", "save_every"):
        if getattr(args, name) < 1:
            return _fail(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    data = Path(args.data)
    if not (data / "training").is_dir():
        return _fail(f"--data {args.data}: no training/ split there; build a data set with python -m sim.demos.collect")
    import hashlib

    tag = hashlib.sha256(json.dumps(cfg.as_dict(), sort_keys=True).encode()).hexdigest()[:8]
    out = Path(args.out or f"runs/lcbc/{''.join(scenes)}-{tag}")
    settings = {"format": FORMAT, "config": cfg.as_dict(), "scenes": scenes, "val_scene": val,
                "data": data_identity(data)}
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    import torch

    torch.set_num_threads(args.threads)
    from tqdm import tqdm

    from policy.lcbc.data import load_bc_data
    from policy.lcbc.lang_table import PhraseTable
    from policy.lcbc.model import LCBCNet
    from sim.cache import atomic_write_text

    ckpt_path = out / "checkpoint.pt"
    ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=False) if ckpt_path.is_file() else None
    if ckpt is not None and ckpt["settings"] != settings:
        diff = sorted(k for k in settings if ckpt["settings"].get(k) != settings[k])
        return _fail(f"{out} holds a training run with other settings ({', '.join(diff)} differ); give another --out "
                     "or the same settings to resume it")
    if ckpt is not None and ckpt["step"] >= cfg.steps and (out / "weights.pt").is_file():
        # a finished run only re-reads its folder: its weights (which eval runs name by sha1) stay as they are
        print(f"{out}: already trained ({ckpt['step']} steps); weights {out / 'weights.pt'}", file=sys.stderr)
        if args.ship:
            ship_weights(out, Path(args.ship))
        return 0
    try:
        train = load_bc_data(data, scenes, cfg.static_size, cfg.gripper_size)
        valid = load_bc_data(data, [val], cfg.static_size, cfg.gripper_size) if val else None
    except ValueError as e:
        return _fail(str(e))
    table = PhraseTable(train.windows + (valid.windows if valid else []), paraphrase=cfg.paraphrase)
    obs_mean, obs_std = train.obs_stats()
    torch.manual_seed(cfg.seed)
    net = LCBCNet(cfg)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    rng = np.random.default_rng(cfg.seed)
    history: dict[str, list] = {"step": [], "loss": [], "l1": [], "val_step": [], "val_l1": [], "val_grip_acc": []}
    step, seconds = 0, 0.0
    if ckpt is not None:
        net.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["opt"])
        rng.bit_generator.state = ckpt["np_rng"]
        torch.set_rng_state(ckpt["torch_rng"])
        history, step, seconds = ckpt["history"], ckpt["step"], ckpt["seconds"]
        print(f"{out}: resuming at step {step} of {cfg.steps}", file=sys.stderr)
    val_batch = valid.batch(np.random.default_rng(12345), VAL_SAMPLES, cfg.chunk, table.of) if valid else None

    def evaluate() -> None:
        if val_batch is None:
            return
        net.eval()
        with torch.no_grad():
            l1s, accs = [], []
            for i in range(0, VAL_SAMPLES, 256):
                part = {k: v[i:i + 256] for k, v in val_batch.items()}
                _, l1, acc = loss_of(net, part, obs_mean, obs_std, cfg, None)
                l1s.append(l1)
                accs.append(acc)
        net.train()
        history["val_step"].append(step)
        history["val_l1"].append(float(np.mean(l1s)))
        history["val_grip_acc"].append(float(np.mean(accs)))

    def save() -> None:
        state = {"settings": settings, "model": net.state_dict(), "opt": opt.state_dict(),
                 "np_rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "history": history,
                 "step": step, "seconds": seconds}
        save_torch(state, ckpt_path)

    out.mkdir(parents=True, exist_ok=True)
    net.train()
    bar = tqdm(total=cfg.steps, initial=step, unit="step", desc=f"lcbc {''.join(scenes)}")
    t0 = time.perf_counter()
    window: list[float] = []
    while step < cfg.steps:
        for group in opt.param_groups:
            group["lr"] = lr_at(step, cfg)
        b = train.batch(rng, cfg.batch, cfg.chunk, table.of)
        loss, l1, _ = loss_of(net, b, obs_mean, obs_std, cfg, rng)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        step += 1
        window.append(l1)
        bar.update(1)
        if step % 50 == 0 or step == cfg.steps:
            history["step"].append(step)
            history["loss"].append(float(loss))
            history["l1"].append(float(np.mean(window)))
            window = []
            bar.set_postfix(l1=f"{history['l1'][-1]:.3f}", **({"val": f"{history['val_l1'][-1]:.3f}"}
                                                                 if history["val_l1"] else {}))
        if step % args.eval_every == 0 or step == cfg.steps:
            evaluate()
        if step % args.save_every == 0 or step == cfg.steps:
            seconds += time.perf_counter() - t0
            t0 = time.perf_counter()
            save()
    bar.close()
    command = "python -m policy.tools.train_lcbc " + " ".join(sys.argv[1:] if argv is None else argv)
    report = {"format": FORMAT, "command": command.strip(), "config": cfg.as_dict(), "scenes": scenes, "val_scene": val,
              "data": settings["data"], "encoder": table.identity, "steps": step, "train_seconds": round(seconds, 1),
              "threads": args.threads, "samples": train.samples, "windows": len(train.windows),
              "final_train_l1": history["l1"][-1] if history["l1"] else None,
              "final_val_l1": history["val_l1"][-1] if history["val_l1"] else None,
              "final_val_grip_acc": history["val_grip_acc"][-1] if history["val_grip_acc"] else None}
    weights = {"format": FORMAT, "config": cfg.as_dict(), "model": net.state_dict(), "obs_mean": obs_mean,
               "obs_std": obs_std, "scenes": scenes, "data": settings["data"], "encoder": table.identity,
               "report": report}
    save_torch(weights, out / "weights.pt")
    atomic_write_text(out / "history.json", json.dumps(history) + "\n")
    atomic_write_text(out / "report.json", json.dumps(report, indent=1) + "\n")
    plot_curve(history, out / "curve.png", f"LCBC on {''.join(scenes)}" + (f" (validation: {val})" if val else ""))
    if args.ship:
        ship_weights(out, Path(args.ship))
    print(f"{out}: {step} steps in {seconds / 60:.1f} min; train L1 {report['final_train_l1']:.4f}"
          + (f", {val} L1 {report['final_val_l1']:.4f}" if val else "") + f"; weights {out / 'weights.pt'}")
    return 0


def plot_curve(history: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.cache import atomic_path

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(history["step"], history["l1"], label="train L1 (50-step mean)")
    if history["val_l1"]:
        ax.plot(history["val_step"], history["val_l1"], "o-", ms=3, label="held-out scene L1")
    ax.set_xlabel("step")
    ax.set_ylabel("masked L1 of relative actions")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
