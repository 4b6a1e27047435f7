"""The instruction router: K-Means over train embeddings, clusters mapped to tasks.

``InstructionRouter.fit`` runs K-Means with k = number of tasks on the train embeddings and
maps clusters one-to-one to tasks by a Hungarian assignment on the train labels (the mapping
that agrees with the most train phrasings). ``route`` embeds an instruction, takes its K-Means
cluster (nearest centroid) and returns ``(task, confidence)``; confidence is the cosine
similarity between the embedding and that cluster's centroid direction. Below the calibrated
``threshold`` the answer is ``("unknown", confidence)``.

A router is saved as a folder: ``router.json`` (tasks, mapping, threshold, settings, encoder
reference) and ``centroids.npy``; the encoder is a registered name or a folder (a fine-tuned
model is kept inside the router folder as ``encoder/``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from lang.encoders import TextEncoder, load_encoder

UNKNOWN = "unknown"
FORMAT_VERSION = 1


def fit_kmeans(embeddings: np.ndarray, k: int, *, seed: int = 0, n_init: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """K-Means (scikit-learn, k-means++ init, ``n_init`` restarts) -> (centroids (k, d), labels (N,))."""
    from sklearn.cluster import KMeans

    if len(embeddings) < k:
        raise ValueError(f"K-Means with k={k} needs at least {k} embeddings, got {len(embeddings)}")
    km = KMeans(n_clusters=k, n_init=n_init, random_state=seed).fit(embeddings.astype(np.float64))
    return km.cluster_centers_.astype(np.float32), km.labels_.astype(np.int64)


def hungarian_mapping(cluster_ids: np.ndarray, task_ids: np.ndarray, k: int) -> np.ndarray:
    """cluster -> task index, one-to-one, maximising the number of train points whose cluster
    maps to their own task (scipy's linear_sum_assignment on the contingency table)."""
    from scipy.optimize import linear_sum_assignment

    counts = np.zeros((k, k), dtype=np.int64)
    np.add.at(counts, (cluster_ids, task_ids), 1)
    rows, cols = linear_sum_assignment(-counts)
    mapping = np.empty(k, dtype=np.int64)
    mapping[rows] = cols
    return mapping


def nearest_centroid(embeddings: np.ndarray, centroids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K-Means assignment (squared Euclidean distance) -> (cluster ids, cosine to that centroid)."""
    d2 = (embeddings**2).sum(1, keepdims=True) - 2.0 * embeddings @ centroids.T + (centroids**2).sum(1)[None, :]
    ids = np.argmin(d2, axis=1)
    unit = centroids / np.maximum(np.linalg.norm(centroids, axis=1, keepdims=True), 1e-12)
    e = embeddings / np.maximum(np.linalg.norm(embeddings, axis=1, keepdims=True), 1e-12)
    conf = np.einsum("nd,nd->n", e, unit[ids])
    return ids, conf.astype(np.float32)


@dataclass
class InstructionRouter:
    """Routes instructions to task names (see the module docstring)."""

    tasks: list[str]
    centroids: np.ndarray  # (k, d) float32, K-Means centroids in embedding space
    cluster_to_task: np.ndarray  # (k,) int, index into tasks
    threshold: float  # confidence below which an instruction is "unknown"
    encoder_ref: str  # registered name or folder of the encoder
    info: dict[str, Any] = field(default_factory=dict)
    encoder: TextEncoder | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(
        cls,
        embeddings: np.ndarray,
        labels: Sequence[str],
        *,
        tasks: Sequence[str] | None = None,
        encoder_ref: str = "",
        threshold: float = -1.0,
        seed: int = 0,
        n_init: int = 10,
        encoder: TextEncoder | None = None,
    ) -> "InstructionRouter":
        """Fit on train embeddings (N, d) with their task labels; k = number of tasks."""
        tasks = list(dict.fromkeys(labels)) if tasks is None else list(tasks)
        index = {t: i for i, t in enumerate(tasks)}
        unknown = sorted(set(labels) - set(index))
        if unknown:
            raise ValueError(f"labels {unknown} are not among the router's tasks")
        task_ids = np.array([index[t] for t in labels], dtype=np.int64)
        k = len(tasks)
        centroids, cluster_ids = fit_kmeans(np.asarray(embeddings, dtype=np.float32), k, seed=seed, n_init=n_init)
        mapping = hungarian_mapping(cluster_ids, task_ids, k)
        info = {"seed": seed, "n_init": n_init, "k": k, "n_train": int(len(labels))}
        return cls(tasks, centroids, mapping, float(threshold), encoder_ref, info, encoder)

    # ------------------------------------------------------------------ routing
    def assign(self, embeddings: np.ndarray) -> tuple[list[str], np.ndarray]:
        """Task names (ignoring the threshold) and confidences for precomputed embeddings."""
        ids, conf = nearest_centroid(np.asarray(embeddings, dtype=np.float32), self.centroids)
        return [self.tasks[self.cluster_to_task[i]] for i in ids], conf

    def route_embeddings(self, embeddings: np.ndarray) -> list[tuple[str, float]]:
        """(task or "unknown", confidence) for precomputed embeddings."""
        names, conf = self.assign(embeddings)
        return [(n if c >= self.threshold else UNKNOWN, float(c)) for n, c in zip(names, conf)]

    def route_batch(self, instructions: Sequence[str]) -> list[tuple[str, float]]:
        """(task or "unknown", confidence) for each instruction."""
        if isinstance(instructions, str):
            raise TypeError("route_batch() takes a list of strings; use route() for one")
        return self.route_embeddings(self.get_encoder().encode(list(instructions)))

    def route(self, instruction: str) -> tuple[str, float]:
        """(task name or "unknown", confidence in [-1, 1]) for one instruction."""
        return self.route_batch([instruction])[0]

    def get_encoder(self) -> TextEncoder:
        if self.encoder is None:
            self.encoder = load_encoder(self.encoder_ref)
        return self.encoder

    # ------------------------------------------------------------------ storage
    def save(self, folder: str | Path) -> None:
        """Write router.json and centroids.npy into ``folder`` (the encoder is not copied)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        np.save(folder / "centroids.npy", self.centroids)
        meta = {
            "format_version": FORMAT_VERSION,
            "tasks": self.tasks,
            "cluster_to_task": [int(i) for i in self.cluster_to_task],
            "threshold": self.threshold,
            "encoder_ref": self.encoder_ref,
            "info": self.info,
        }
        (folder / "router.json").write_text(json.dumps(meta, indent=2) + "\n")

    @classmethod
    def load(cls, folder: str | Path) -> "InstructionRouter":
        """Read a router saved by :meth:`save`. A relative encoder_ref is relative to ``folder``."""
        folder = Path(folder)
        meta_path = folder / "router.json"
        if not meta_path.is_file():
            raise FileNotFoundError(f"no router at {folder} (router.json missing)")
        meta = json.loads(meta_path.read_text())
        if meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"{meta_path}: format_version {meta.get('format_version')} != {FORMAT_VERSION}")
        ref = meta["encoder_ref"]
        if ref.startswith("./"):
            ref = str((folder / ref).resolve())
        centroids = np.load(folder / "centroids.npy")
        return cls(
            tasks=list(meta["tasks"]),
            centroids=centroids.astype(np.float32),
            cluster_to_task=np.asarray(meta["cluster_to_task"], dtype=np.int64),
            threshold=float(meta["threshold"]),
            encoder_ref=ref,
            info=dict(meta.get("info", {})),
        )
