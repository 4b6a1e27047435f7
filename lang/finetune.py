"""Fine-tune a sentence encoder so that phrasings of one task embed close together.

Uses sentence-transformers' ``SentenceTransformerTrainer`` with one of three losses:

- ``batch_all_triplet``: (sentence, task label) rows, BatchAllTripletLoss on every valid
  triplet in a batch; batches grouped by label so each holds several phrasings of few tasks.
- ``batch_hard_soft_margin``: the same data, the hardest positive / negative per anchor.
- ``mnrl``: (phrasing, other phrasing of the same task) pairs, MultipleNegativesRankingLoss
  with in-batch negatives; batches only avoid repeated texts, so two pairs of one task can
  meet in a batch and then count as each other's negatives.
- ``mnrl_distinct``: the same pairs and loss, but every batch holds at most one pair per task,
  so every in-batch negative really is another task.
- ``cosine_pairs``: labelled pairs, CosineSimilarityLoss (MSE of the cosine against the label):
  each phrasing meets one phrasing of its own task (target 1) and ``negatives`` of other tasks
  (target 0), so phrasings of a task collapse together and tasks end up near-orthogonal.

The default settings were picked by cross-validation on the train phrasings only
(``python -m lang.tools.select``; see results/lang/finetune_selection.md).

CLI: ``python -m lang.finetune --out DIR [--encoder minilm|PATH] [--epochs 3] [--lr ...]``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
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

LOSSES = ("batch_all_triplet", "batch_hard_soft_margin", "mnrl", "mnrl_distinct", "cosine_pairs")


SCALE_BEFORE = 20.0  # MultipleNegativesRankingLoss's default, which every setting used before ``scale`` existed


@dataclass(frozen=True)
class FinetuneConfig:
    """Settings of one fine-tuning run (all of them enter the router's cache key)."""

    # defaults: the best of lang.tools.select's candidates (results/lang/finetune_selection.md)
    loss: str = "mnrl_distinct"
    epochs: float = 3.0
    lr: float = 5e-4
    batch_size: int = 32
    margin: float = 0.5  # BatchAllTripletLoss margin (Euclidean, on unit vectors: 0..2)
    warmup_ratio: float = 0.1
    seed: int = 0
    negatives: int = 1  # cosine_pairs: other-task pairs per phrasing
    scale: float = 10.0  # mnrl losses: the cosine's multiplier in the softmax (1 / temperature)

    def asdict(self) -> dict:
        """The settings; fields added later only where the loss reads them and they differ from
        their defaults, so that the cache keys of routers fine-tuned before them stay valid."""
        d = asdict(self)
        if self.loss != "cosine_pairs":
            d.pop("negatives")
        if not self.loss.startswith("mnrl") or self.scale == SCALE_BEFORE:
            d.pop("scale")
        return d

    def __post_init__(self) -> None:
        if self.loss not in LOSSES:
            raise ValueError(f"unknown loss {self.loss!r}; choose one of: {', '.join(LOSSES)}")
        if self.epochs <= 0 or self.lr <= 0 or self.margin <= 0:
            raise ValueError(f"epochs, lr and margin must be positive, got {self.epochs}, {self.lr}, {self.margin}")
        if self.batch_size < 4 or self.batch_size % 2:
            raise ValueError(f"batch_size must be an even number >= 4, got {self.batch_size}")
        if not 0 <= self.warmup_ratio < 1:
            raise ValueError(f"warmup_ratio must be in [0, 1), got {self.warmup_ratio}")
        if self.scale <= 0:
            raise ValueError(f"scale must be positive, got {self.scale}")
        if self.negatives < 1:
            raise ValueError(f"negatives must be >= 1, got {self.negatives}")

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
    """(datasets.Dataset, task index of each row)."""
    from datasets import Dataset

    tasks = list(instructions)
    if cfg.loss.startswith("mnrl"):
        # each phrasing is an anchor once; its positive is the next one in a seeded shuffle of its task
        rng = random.Random(cfg.seed)
        anchors, positives, rows = [], [], []
        for ti, t in enumerate(tasks):
            perm = list(instructions[t])
            if len(perm) < 2:
                continue
            rng.shuffle(perm)
            for i, p in enumerate(perm):
                anchors.append(p)
                positives.append(perm[(i + 1) % len(perm)])
                rows.append(ti)
        return Dataset.from_dict({"anchor": anchors, "positive": positives}), rows
    if cfg.loss == "cosine_pairs":
        # each phrasing: its next in a seeded shuffle of its task (1.0), `negatives` others (0.0)
        rng = random.Random(cfg.seed)
        s1, s2, score, rows = [], [], [], []
        for ti, t in enumerate(tasks):
            perm = list(instructions[t])
            rng.shuffle(perm)
            others = [u for u in tasks if u != t]
            for i, p in enumerate(perm):
                if len(perm) >= 2:
                    s1.append(p), s2.append(perm[(i + 1) % len(perm)]), score.append(1.0), rows.append(ti)
                for u in rng.sample(others, min(cfg.negatives, len(others))):
                    s1.append(p), s2.append(rng.choice(instructions[u])), score.append(0.0), rows.append(ti)
        return Dataset.from_dict({"sentence1": s1, "sentence2": s2, "score": score}), rows
    texts = [p for t in tasks for p in instructions[t]]
    labels = [i for i, t in enumerate(tasks) for _ in instructions[t]]
    return Dataset.from_dict({"sentence": texts, "label": labels}), labels


def _distinct_task_batches(row_tasks: list[int], batch_size: int, rng: np.random.Generator | None) -> list[list[int]]:
    """Batches holding at most one row per task: each batch takes one row from each of the
    ``batch_size`` tasks with the most rows left (ties in random order). The number of batches
    depends only on the counts, so ``__len__`` can be computed without a generator."""
    by_task: dict[int, list[int]] = {}
    for i, t in enumerate(row_tasks):
        by_task.setdefault(t, []).append(i)
    if rng is not None:
        for rows in by_task.values():
            rng.shuffle(rows)
    batches = []
    while any(by_task.values()):
        live = [t for t, rows in by_task.items() if rows]
        order = rng.permutation(len(live)) if rng is not None else np.arange(len(live))
        ranked = sorted((live[j] for j in order), key=lambda t: -len(by_task[t]))  # stable: keeps random ties
        batches.append([by_task[t].pop() for t in ranked[:batch_size]])
    return batches


def _samplers():
    """(BatchSamplers, DefaultBatchSampler) across sentence-transformers versions."""
    try:  # sentence-transformers >= 6
        from sentence_transformers.base.sampler import BatchSamplers, DefaultBatchSampler
    except ImportError:  # pragma: no cover - older releases
        from sentence_transformers.sampler import DefaultBatchSampler
        from sentence_transformers.training_args import BatchSamplers
    return BatchSamplers, DefaultBatchSampler


def _distinct_task_sampler(row_tasks: list[int]):
    """A batch-sampler factory for the trainer (``batch_sampler=`` accepts a callable)."""
    DefaultBatchSampler = _samplers()[1]

    class DistinctTaskBatchSampler(DefaultBatchSampler):
        def __iter__(self):
            rng = np.random.default_rng([self.seed, self.epoch])
            yield from _distinct_task_batches(row_tasks, self.batch_size, rng)

        def __len__(self) -> int:
            return len(_distinct_task_batches(row_tasks, self.batch_size, None))

    def make(dataset, batch_size, drop_last, valid_label_columns=None, generator=None, seed=0):
        return DistinctTaskBatchSampler(dataset, batch_size=batch_size, drop_last=drop_last,
                                        valid_label_columns=valid_label_columns, generator=generator, seed=seed)

    return make


def _loss(model, cfg: FinetuneConfig):
    try:  # sentence-transformers >= 5.x
        from sentence_transformers.sentence_transformer import losses
    except ImportError:  # pragma: no cover - older releases
        from sentence_transformers import losses

    if cfg.loss == "batch_all_triplet":
        return losses.BatchAllTripletLoss(model, margin=cfg.margin)
    if cfg.loss == "batch_hard_soft_margin":
        return losses.BatchHardSoftMarginTripletLoss(model)
    if cfg.loss == "cosine_pairs":
        return losses.CosineSimilarityLoss(model)
    return losses.MultipleNegativesRankingLoss(model, scale=cfg.scale)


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
    # Train a fresh copy, so that a caller's loaded encoder is left untouched.
    base = load_encoder(encoder.path if isinstance(encoder, TextEncoder) else encoder)
    model = base.model

    import torch
    from sentence_transformers import SentenceTransformerTrainer, SentenceTransformerTrainingArguments
    from transformers import set_seed
    from transformers.utils import logging as hf_logging

    hf_logging.set_verbosity_error()
    set_seed(config.seed)
    torch.manual_seed(config.seed)
    np.random.seed(config.seed)

    BatchSamplers = _samplers()[0]
    dataset, row_tasks = _dataset(instructions, config)
    if config.loss == "mnrl_distinct":
        sampler = _distinct_task_sampler(row_tasks)
    elif config.loss in ("mnrl", "cosine_pairs"):
        sampler = BatchSamplers.NO_DUPLICATES if config.loss == "mnrl" else BatchSamplers.BATCH_SAMPLER
    else:
        sampler = BatchSamplers.GROUP_BY_LABEL
    import transformers

    # transformers 5 takes the warmup share as a float warmup_steps; 4 calls it warmup_ratio
    warmup = ({"warmup_steps": float(config.warmup_ratio)} if int(transformers.__version__.split(".")[0]) >= 5
              else {"warmup_ratio": config.warmup_ratio})
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="lang-finetune-") as tmp:
        args = SentenceTransformerTrainingArguments(
            output_dir=tmp,
            num_train_epochs=config.epochs,
            per_device_train_batch_size=config.batch_size,
            learning_rate=config.lr,
            **warmup,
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
        quiet = contextlib.nullcontext() if progress else contextlib.redirect_stderr(io.StringIO())
        with quiet:  # the trainer draws a "Computing widget examples" bar for the model card
            trainer = SentenceTransformerTrainer(model=model, args=args, train_dataset=dataset,
                                                 loss=_loss(model, config))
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
        "config": config.asdict(),
        "base_encoder": encoder.identity if isinstance(encoder, TextEncoder) else base.identity,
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
    p.add_argument("--negatives", type=int, default=d.negatives, help="cosine_pairs: other-task pairs per phrasing")
    p.add_argument("--scale", type=float, default=d.scale, help="mnrl losses: softmax scale (1 / temperature)")
    a = p.parse_args(argv)
    try:
        cfg = FinetuneConfig(a.loss, a.epochs, a.lr, a.batch_size, a.margin, a.warmup_ratio, a.seed, a.negatives,
                             a.scale)
        instructions = load_instructions(a.instructions, min_per_task=2)
        info = finetune(instructions, a.out, encoder=a.encoder, config=cfg, progress=True)
    except (ValueError, ImportError) as exc:
        p.error(str(exc))
    print(json.dumps(info, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
