"""The in-domain gate: is an instruction about this desk at all?

A fine-tuned encoder is trained only to tell the tasks apart, and it loses the sense of what
is unrelated: in cross-validation on the train data, out-of-domain sentences reach cosine 0.74
to 0.94 to a fine-tuned K-Means centroid, above the 1 % quantile of real held-out phrasings
(results/lang/finetune_selection.md; raw MiniLM: 0.56 against 0.68).
So the gate scores an instruction with the *base* (not fine-tuned) encoder, as its cosine
similarity to the nearest train phrasing, and rejects it below a threshold.

The threshold is calibrated on train-side data only: in-domain scores are leave-fold-out (each
train phrasing against the phrasings of the other folds, as a new phrasing would be), and
out-of-domain scores come from ``ood_train.json``, a list of unrelated sentences kept apart
from the ``ood.json`` probes that the report uses. The threshold minimises false rejections
plus false acceptances, in the middle of the widest gap among the best.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import Mapping

import numpy as np


def nearest_similarity(emb: np.ndarray, refs: np.ndarray) -> np.ndarray:
    """Cosine of each (unit) row of ``emb`` to its nearest (unit) row of ``refs``."""
    if len(refs) == 0:
        raise ValueError("the gate needs at least one reference phrasing")
    return (np.asarray(emb, np.float32) @ np.asarray(refs, np.float32).T).max(axis=1)


def fold_ids(instructions: Mapping[str, list[str]], n_folds: int, seed: int = 0) -> np.ndarray:
    """A fold index for every phrasing (task by task, as lang.instructions.flatten orders them):
    each task's phrasings are shuffled (seeded) and dealt round-robin into the folds."""
    if n_folds < 2:
        raise ValueError(f"n_folds must be >= 2, got {n_folds}")
    rng = random.Random(seed)
    out = []
    for ps in instructions.values():
        order = list(range(len(ps)))
        rng.shuffle(order)
        f = np.empty(len(ps), dtype=np.int64)
        for rank, i in enumerate(order):
            f[i] = rank % n_folds
        out.append(f)
    return np.concatenate(out)


def leave_fold_out_scores(emb: np.ndarray, folds: np.ndarray) -> np.ndarray:
    """Each row's nearest-phrasing similarity among the rows of the other folds."""
    sims = np.asarray(emb, np.float32) @ np.asarray(emb, np.float32).T
    sims[folds[:, None] == folds[None, :]] = -np.inf
    return sims.max(axis=1)


GATE_RULES = ("no_false_reject", "min_errors", "ood_rate")


def calibrate_threshold(in_scores: np.ndarray, ood_scores: np.ndarray, rule: str = "min_errors",
                        ood_rate: float | None = None) -> dict:
    """The gate's threshold on calibration scores, by ``rule``:

    - ``min_errors``: minimise (share of in-domain rejected) + (share of OOD accepted). Candidates
      are the midpoints between neighbouring scores (and just below / above all of them); among
      equally good ones the midpoint of the widest gap wins.
    - ``no_false_reject``: reject no in-domain calibration score: the midpoint between the lowest
      in-domain score and the highest out-of-domain score below it (or a little below the lowest
      in-domain score when none is). A rejected real instruction stops the robot; an accepted
      unrelated one is routed to some task, which a user sees at once.
    - ``ood_rate``: accept ``ood_rate`` of the out-of-domain calibration scores: the threshold is their
      (1 - ood_rate) quantile (numpy's linear interpolation). For a gate in the fine-tuned encoder's
      space, whose in-domain calibration scores come from phrasings it was trained on (so too high to
      say where held-out ones fall).

    Returns the threshold with the rates it gives on the calibration data.
    """
    in_scores, ood_scores = np.asarray(in_scores, float), np.asarray(ood_scores, float)
    if rule not in GATE_RULES:
        raise ValueError(f"unknown gate rule {rule!r}; choose one of: {', '.join(GATE_RULES)}")
    if not len(in_scores) or not len(ood_scores):
        raise ValueError("calibration needs in-domain and out-of-domain scores")
    if rule == "ood_rate":
        if ood_rate is None or not 0.0 < ood_rate < 1.0:
            raise ValueError(f"rule 'ood_rate' needs an ood_rate between 0 and 1, got {ood_rate!r}")
        t = float(np.quantile(ood_scores, 1.0 - ood_rate))
        return {"threshold": t, "rule": rule, "ood_rate": float(ood_rate),
                "in_domain_rejected": float((in_scores < t).mean()), "ood_accepted": float((ood_scores >= t).mean()),
                "gap": float(in_scores.min()) - t, "in_domain_min": float(in_scores.min()),
                "ood_max": float(ood_scores.max()), "n_in_domain": int(len(in_scores)), "n_ood": int(len(ood_scores))}
    if rule == "no_false_reject":
        low = float(in_scores.min())
        below = ood_scores[ood_scores < low]
        t = (low + float(below.max())) / 2 if len(below) else low - 1e-3
        return {"threshold": t, "rule": rule, "in_domain_rejected": float((in_scores < t).mean()),
                "ood_accepted": float((ood_scores >= t).mean()), "gap": low - (float(below.max()) if len(below) else t),
                "in_domain_min": low, "ood_max": float(ood_scores.max()), "n_in_domain": int(len(in_scores)),
                "n_ood": int(len(ood_scores))}
    values = np.unique(np.concatenate([in_scores, ood_scores]))
    cands = np.concatenate([[values[0] - 1e-3], (values[:-1] + values[1:]) / 2, [values[-1] + 1e-3]])
    gaps = np.concatenate([[0.0], values[1:] - values[:-1], [0.0]])
    frr = (in_scores[None, :] < cands[:, None]).mean(axis=1)
    far = (ood_scores[None, :] >= cands[:, None]).mean(axis=1)
    cost = frr + far
    best = np.flatnonzero(np.isclose(cost, cost.min()))
    i = best[np.argmax(gaps[best])]
    return {"threshold": float(cands[i]), "rule": rule, "in_domain_rejected": float(frr[i]),
            "ood_accepted": float(far[i]), "gap": float(gaps[i]), "in_domain_min": float(in_scores.min()),
            "ood_max": float(ood_scores.max()), "n_in_domain": int(len(in_scores)), "n_ood": int(len(ood_scores))}


@dataclass
class InDomainGate:
    """Reference embeddings (base encoder, unit rows) and the calibrated threshold."""

    refs: np.ndarray
    threshold: float

    def score(self, emb: np.ndarray) -> np.ndarray:
        return nearest_similarity(emb, self.refs)
