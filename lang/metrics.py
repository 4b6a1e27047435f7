"""Clustering and routing metrics (scikit-learn): silhouette, ARI, NMI, routing accuracy."""

from __future__ import annotations

from typing import Sequence

import numpy as np


def clustering_scores(embeddings: np.ndarray, cluster_ids: np.ndarray, task_labels: Sequence[str]) -> dict[str, float]:
    """Scores of a clustering of ``embeddings`` against the true task labels.

    - ``silhouette``: mean silhouette of the K-Means clusters, scikit-learn's default Euclidean
      distance (the paper's measure of cluster separation).
    - ``silhouette_cosine``: the same with cosine distance.
    - ``silhouette_tasks``: Euclidean, with the true task labels as the clusters.
    - ``ari`` / ``nmi``: adjusted Rand index and normalised mutual information, clusters vs tasks.
    """
    from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score, silhouette_score

    labels = np.asarray(task_labels)
    out = {
        "ari": float(adjusted_rand_score(labels, cluster_ids)),
        "nmi": float(normalized_mutual_info_score(labels, cluster_ids)),
        "silhouette": float("nan"),
        "silhouette_cosine": float("nan"),
        "silhouette_tasks": float("nan"),
    }
    if 1 < len(set(cluster_ids.tolist())) < len(embeddings):
        out["silhouette"] = float(silhouette_score(embeddings, cluster_ids))
        out["silhouette_cosine"] = float(silhouette_score(embeddings, cluster_ids, metric="cosine"))
    if 1 < len(set(labels.tolist())) < len(embeddings):
        out["silhouette_tasks"] = float(silhouette_score(embeddings, labels))
    return out


def accuracy(predicted: Sequence[str], truth: Sequence[str]) -> float:
    """Fraction of exact matches (an "unknown" counts as wrong)."""
    if len(predicted) != len(truth):
        raise ValueError(f"{len(predicted)} predictions for {len(truth)} labels")
    if not truth:
        return float("nan")
    return float(np.mean([p == t for p, t in zip(predicted, truth)]))
