"""Cross-validation over train phrasings: used to pick fine-tuning settings and to calibrate
the router's rejection threshold without ever touching the test set.

Each task's phrasings are shuffled (seeded) and dealt into ``n_folds`` folds. For each fold the
encoder is fine-tuned (or not) on the other folds only, a router is fitted on them, and the
held-out phrasings are routed: their accuracy and their confidences are what a new, unseen
phrasing of a known task would get.
"""

from __future__ import annotations

import random
import tempfile
import time
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from lang.encoders import TextEncoder, load_encoder
from lang.finetune import FinetuneConfig, finetune
from lang.instructions import flatten
from lang.metrics import accuracy, clustering_scores
from lang.router import InstructionRouter, nearest_centroid


def split_folds(instructions: Mapping[str, list[str]], n_folds: int, seed: int = 0) -> list[tuple[dict, dict]]:
    """[(train part, held-out part)] per fold; every task keeps >= 1 phrasing in each part."""
    if n_folds < 2:
        raise ValueError(f"n_folds must be >= 2, got {n_folds}")
    short = [t for t, ps in instructions.items() if len(ps) < n_folds]
    if short:
        raise ValueError(f"{n_folds}-fold cross-validation needs >= {n_folds} phrasings per task; too few for {short}")
    rng = random.Random(seed)
    dealt: dict[str, list[list[str]]] = {}
    for t, ps in instructions.items():
        ps = list(ps)
        rng.shuffle(ps)
        dealt[t] = [ps[f::n_folds] for f in range(n_folds)]
    folds = []
    for f in range(n_folds):
        held = {t: dealt[t][f] for t in instructions}
        rest = {t: [p for g in range(n_folds) if g != f for p in dealt[t][g]] for t in instructions}
        folds.append((rest, held))
    return folds


@dataclass
class CrossValResult:
    """Per-fold numbers and the pooled held-out confidences."""

    folds: list[dict] = field(default_factory=list)
    heldout_conf: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    heldout_correct: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    heldout_errors: list[dict] = field(default_factory=list)  # misrouted held-out train phrasings
    ood_conf: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))  # per fold, pooled

    def mean(self, key: str) -> float:
        return float(np.mean([f[key] for f in self.folds]))

    def summary(self) -> dict[str, float]:
        keys = ("heldout_accuracy", "ari", "nmi", "silhouette", "finetune_seconds")
        return {k: self.mean(k) for k in keys} | {"n_heldout": int(len(self.heldout_conf))}


def cross_validate(
    instructions: Mapping[str, list[str]],
    *,
    encoder: str | TextEncoder,
    finetune_config: FinetuneConfig | None,
    n_folds: int = 3,
    seed: int = 0,
    n_init: int = 10,
    ood_texts: Sequence[str] = (),
    log=None,
) -> CrossValResult:
    """Run the fold loop (see the module docstring). ``finetune_config=None``: raw encoder.

    ``ood_texts`` (out-of-domain train sentences) are routed by every fold's router too; their
    confidences are pooled into ``ood_conf``."""
    base = encoder if isinstance(encoder, TextEncoder) else load_encoder(encoder)
    res = CrossValResult()
    confs, corrects, oconfs = [], [], []
    for f, (rest, held) in enumerate(split_folds(instructions, n_folds, seed)):
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="lang-cv-") as tmp:
            if finetune_config is None:
                enc, ft_s = base, 0.0
            else:
                info = finetune(rest, tmp, encoder=base, config=finetune_config)
                enc, ft_s = load_encoder(tmp), info["train_seconds"]
            texts, labels = flatten(rest)
            htexts, hlabels = flatten(held)
            emb, hemb = enc.encode(texts), enc.encode(htexts)
            oemb = enc.encode(list(ood_texts))
        router = InstructionRouter.fit(emb, labels, tasks=list(instructions), seed=seed, n_init=n_init)
        cluster_ids, _ = nearest_centroid(emb, router.centroids)
        scores = clustering_scores(emb, cluster_ids, labels)
        pred, conf = router.assign(hemb)
        row = {"fold": f, "heldout_accuracy": accuracy(pred, hlabels), "finetune_seconds": ft_s, **scores,
               "seconds": time.perf_counter() - t0}
        res.folds.append(row)
        confs.append(conf)
        if len(oemb):
            oconfs.append(router.assign(oemb)[1])
        corrects.append(np.array([p == t for p, t in zip(pred, hlabels)]))
        res.heldout_errors += [{"fold": f, "instruction": x, "task": t, "routed": p, "confidence": round(float(c), 4)}
                               for x, t, p, c in zip(htexts, hlabels, pred, conf) if p != t]
        if log:
            log(f"  fold {f + 1}/{n_folds}: held-out acc {row['heldout_accuracy']:.3f}, ARI {row['ari']:.3f}, "
                f"{row['seconds']:.1f} s")
    res.heldout_conf = np.concatenate(confs)
    res.heldout_correct = np.concatenate(corrects)
    if oconfs:
        res.ood_conf = np.concatenate(oconfs)
    return res
