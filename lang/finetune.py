"""Fine-tune a sentence encoder so that phrasings of one task embed close together.

Uses sentence-transformers' ``SentenceTransformerTrainer`` with one of three losses:

- ``batch_all_triplet``: (sentence, task label) rows, BatchAllTripletLoss on every valid
  triplet in a batch; batches grouped by label so each holds several phrasings of few tasks.
- ``batch_hard_soft_margin``: the same data, the hardest positive / negative per anchor.
- ``mnrl``: (phrasing, other phrasing of the same task) pairs, MultipleNegativesRankingLoss
  with in-batch negatives.

The default settings were picked by cross-validation on the train phrasings only
(``python -m lang.select``; see results/lang/finetune_selection.md).

CLI: ``python -m lang.finetune --out DIR [--encoder minilm|PATH] [--epochs 3] [--lr ...]``.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Mapping

import numpy as np

from lang.encoders import DEFAULT_ENCODER, TextEncoder, load_encoder, set_offline
from lang.instructions import TRAIN_PATH, fingerprint, load_instructions

LOSSES = ("batch_all_triplet", "batch_hard_soft_margin", "mnrl")


@dataclass(frozen=True)
class FinetuneConfig:
    """Settings of one fine-tuning run (all of them enter the router's cache key)."""

    loss: str = "batch_all_triplet"
    epochs: float = 3.0
    lr: float = 2e-4
    batch_size: int = 32
    margin: float = 0.5  # BatchAllTripletLoss margin (Euclidean, on unit vectors: 0..2)
    warmup_ratio: float = 0.1
    seed: int = 0

    def __post_init__(self) -> None:
        if self.loss not in LOSSES:
            raise ValueError(f"unknown loss {self.loss!r}; choose one of: {', '.join(LOSSES)}")
        if self.epochs <= 0 or self.lr <= 0 or self.margin <= 0:
            raise ValueError(f"epochs, lr and margin must be positive, got {self.epochs}, {self.lr}, {self.margin}")
        if self.batch_size < 4 or self.batch_size % 2:
            raise ValueError(f"batch_size must be an even number >= 4, got {self.batch_size}")
        if not 0 <= self.warmup_ratio < 1:
            raise ValueError(f"warmup_ratio must be in [0, 1), got {self.warmup_ratio}")

    @classmethod
    def from_dict(cls, d: Mapping[str, object]) -> "FinetuneConfig":
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown fine-tuning settings {unknown}; valid: {', '.join(sorted(names))}")
        return cls(**d)  # type: ignore[arg-type]


def _require_training_libs() -> None:
    missing = []
    for mod in ("datasets", "accelerate"):
        try:
            __import__(mod)
        except ImportError:
            missing.append(mod)
    if missing:
        raise ImportError(
            f"fine-tuning needs {', '.join(missing)} (sentence-transformers' trainer); "
            'install them with: pip install "sentence-transformers[train]"'
        )


def _dataset(instructions: Mapping[str, list[str]], cfg: FinetuneConfig):
    from datasets import Dataset

    tasks = list(instructions)
    if cfg.loss == "mnrl":
        rng = random.Random(cfg.seed)
        anchors, positives = [], []
        for t in tasks:
            ps = list(instructions[t])
            if len(ps) < 2:
                continue
            perm = ps[:]
            rng.shuffle(perm)
            for i, p in enumerate(perm):
                anchors.append(p)
                positives.append(perm[(i + 1) % len(perm)])
        return Dataset.from_dict({"anchor": anchors, "positive": positives})
    texts = [p for t in tasks for p in instructions[t]]
    labels = [i for i, t in enumerate(tasks) for _ in instructions[t]]
    return Dataset.from_dict({"sentence": texts, "label": labels})


def _loss(model, cfg: FinetuneConfig):
    from sentence_transformers import losses

    if cfg.loss == "batch_all_triplet":
        return losses.BatchAllTripletLoss(model, margin=cfg.margin)
    if cfg.loss == "batch_hard_soft_margin":
        return losses.BatchHardSoftMarginTripletLoss(model)
    return losses.MultipleNegativesRankingLoss(model)


def finetune(
    instructions: Mapping[str, list[str]],
    out_dir: str | Path,
    *,
    encoder: str | TextEncoder = DEFAULT_ENCODER,
    config: FinetuneConfig = FinetuneConfig(),
    progress: bool = False,
) -> dict:
    """Fine-tune ``encoder`` on ``instructions`` and save the model to ``out_dir``.

    Returns (and writes to ``out_dir/finetune_info.json``) what was done: settings, base
    encoder identity, instruction fingerprint, number of steps, final loss and seconds.
    Deterministic for a given seed on the CPU with one thread.
    """
    _require_training_libs()
    set_offline()
    base = encoder if isinstance(encoder, TextEncoder) else load_encoder(encoder)
    # Train a fresh copy so the caller's encoder is left untouched.
    fresh = load_encoder(base.path)
    model = fresh.model

    import torch
    from sentence_transformers import SentenceTransformerTrainer, SentenceTransformerTrainingArguments
    from sentence_transformers.base.sampler import BatchSamplers
    from transformers import set_seed
    from transformers.utils import logging as hf_logging

    hf_logging.set_verbosity_error()
    set_seed(config.seed)
    torch.manual_seed(config.seed)
    np.random.seed(config.seed)

    dataset = _dataset(instructions, config)
    sampler = BatchSamplers.NO_DUPLICATES if config.loss == "mnrl" else BatchSamplers.GROUP_BY_LABEL
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="lang-finetune-") as tmp:
        args = SentenceTransformerTrainingArguments(
            output_dir=tmp,
            num_train_epochs=config.epochs,
            per_device_train_batch_size=config.batch_size,
            learning_rate=config.lr,
            warmup_ratio=config.warmup_ratio,
            seed=config.seed,
            data_seed=config.seed,
            batch_sampler=sampler,
            save_strategy="no",
            eval_strategy="no",
            logging_strategy="steps",
            logging_steps=1,
            report_to="none",
            use_cpu=True,
            dataloader_num_workers=0,
            disable_tqdm=not progress,
        )
        trainer = SentenceTransformerTrainer(model=model, args=args, train_dataset=dataset, loss=_loss(model, config))
        if not progress:
            from transformers.trainer_callback import PrinterCallback

            trainer.remove_callback(PrinterCallback)
        result = trainer.train()
        losses = [row["loss"] for row in trainer.state.log_history if "loss" in row]
    seconds = time.perf_counter() - t0
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model.save(str(out_dir))
    info = {
        "config": asdict(config),
        "base_encoder": base.identity,
        "instructions_sha256": fingerprint(instructions),
        "n_phrasings": sum(len(v) for v in instructions.values()),
        "n_tasks": len(instructions),
        "steps": int(result.global_step),
        "first_loss": losses[0] if losses else None,
        "final_loss": losses[-1] if losses else None,
        "train_seconds": round(seconds, 2),
        "torch_threads": torch.get_num_threads(),
    }
    (out_dir / "finetune_info.json").write_text(json.dumps(info, indent=2) + "\n")
    return info


def main(argv: list[str] | None = None) -> int:
    d = FinetuneConfig()
    p = argparse.ArgumentParser(prog="python -m lang.finetune", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="folder to save the fine-tuned model to")
    p.add_argument("--encoder", default=DEFAULT_ENCODER, help="base encoder: 'minilm' or a local model folder")
    p.add_argument("--instructions", default=str(TRAIN_PATH), help="train instruction file {task: [phrasing, ...]}")
    p.add_argument("--loss", default=d.loss, choices=LOSSES)
    p.add_argument("--epochs", type=float, default=d.epochs)
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--margin", type=float, default=d.margin)
    p.add_argument("--warmup-ratio", type=float, default=d.warmup_ratio)
    p.add_argument("--seed", type=int, default=d.seed)
    a = p.parse_args(argv)
    try:
        cfg = FinetuneConfig(a.loss, a.epochs, a.lr, a.batch_size, a.margin, a.warmup_ratio, a.seed)
        instructions = load_instructions(a.instructions, min_per_task=2)
        info = finetune(instructions, a.out, encoder=a.encoder, config=cfg, progress=True)
    except (ValueError, ImportError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(info, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
