"""The instruction router: K-Means over train embeddings, clusters mapped to tasks, and an
in-domain gate that answers "unknown" for instructions about something else.

``InstructionRouter.fit`` runs K-Means with k = number of tasks on the train embeddings and
maps clusters one-to-one to tasks by a Hungarian assignment on the train labels (the mapping
that agrees with the most train phrasings). Routing embeds an instruction, takes its K-Means
cluster (nearest centroid) and that cluster's task. The gate (lang.gate) scores the
instruction with the base encoder against the train phrasings; below its calibrated threshold
the answer is ``unknown``. ``route`` returns ``(task or "unknown", confidence)`` where the
confidence is that gate score (cosine similarity to the nearest train phrasing, base encoder).

With a ``speller`` (lang.spelling) each instruction's mistyped words are repaired first, and both
encoders and the gate see the repaired text.

Saved as a folder: ``router.json`` (tasks, mapping, threshold, settings, encoder references, the
speller's vocabulary and settings), ``centroids.npy`` and ``gate_refs.npy``; a fine-tuned encoder
lives inside as ``encoder/``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from lang.encoders import TextEncoder, load_encoder
from lang.gate import InDomainGate
from lang.spelling import Speller, SpellerSettings, english_words

UNKNOWN = "unknown"
FORMAT_VERSION = 3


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


@dataclass(frozen=True)
class Route:
    """One routing decision, with the numbers behind it."""

    task: str  # task name, or "unknown" when the gate rejects the instruction
    confidence: float  # gate score: cosine to the nearest train phrasing (base encoder)
    cluster_task: str  # the K-Means cluster's task, even when rejected
    cluster_similarity: float  # cosine to that cluster's centroid (routing encoder)
    text: str | None = None  # what was routed: the instruction after spelling repair (None: not recorded)


@dataclass
class InstructionRouter:
    """Routes instructions to task names (see the module docstring)."""

    tasks: list[str]
    centroids: np.ndarray  # (k, d) float32, K-Means centroids in the routing encoder's space
    cluster_to_task: np.ndarray  # (k,) int, index into tasks
    encoder_ref: str  # routing encoder: registered name or folder
    gate: InDomainGate | None = None  # None: nothing is rejected, confidence = cluster similarity
    gate_encoder_ref: str | None = None  # base encoder of the gate (None: the routing encoder)
    info: dict[str, Any] = field(default_factory=dict)
    encoder: TextEncoder | None = field(default=None, repr=False)
    gate_encoder: TextEncoder | None = field(default=None, repr=False)
    speller: Speller | None = field(default=None, repr=False)  # repairs typing errors before routing
    runtime: str = "torch"  # lang.encoders runtime its encoders embed with, when fitted and when routing

    @property
    def threshold(self) -> float:
        """Gate scores below this are rejected as unknown (-inf without a gate)."""
        return self.gate.threshold if self.gate is not None else float("-inf")

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(
        cls,
        embeddings: np.ndarray,
        labels: Sequence[str],
        *,
        tasks: Sequence[str] | None = None,
        encoder_ref: str = "",
        gate: InDomainGate | None = None,
        gate_encoder_ref: str | None = None,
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
        return cls(tasks, centroids, mapping, encoder_ref, gate, gate_encoder_ref, info, encoder)

    # ------------------------------------------------------------------ routing
    def assign(self, embeddings: np.ndarray) -> tuple[list[str], np.ndarray]:
        """Cluster task names (no gate) and cosine to the centroid, for routing-space embeddings."""
        ids, sim = nearest_centroid(np.asarray(embeddings, dtype=np.float32), self.centroids)
        return [self.tasks[self.cluster_to_task[i]] for i in ids], sim

    def route_embeddings(self, embeddings: np.ndarray, gate_embeddings: np.ndarray | None = None) -> list[Route]:
        """Routes for precomputed embeddings (routing space; gate space if it differs)."""
        names, sim = self.assign(embeddings)
        if self.gate is None:
            return [Route(n, float(s), n, float(s)) for n, s in zip(names, sim)]
        score = self.gate.score(embeddings if gate_embeddings is None else gate_embeddings)
        return [Route(n if g >= self.gate.threshold else UNKNOWN, float(g), n, float(s))
                for n, g, s in zip(names, score, sim)]

    def route_details(self, instructions: Sequence[str]) -> list[Route]:
        """A :class:`Route` per instruction."""
        if isinstance(instructions, str):
            raise TypeError("expected a list of instructions, not a single string")
        texts = self.repair(instructions)
        emb = self.get_encoder().encode(texts)
        gate_emb = None
        if self.gate is not None and self.gate_encoder_ref not in (None, self.encoder_ref):
            gate_emb = self.get_gate_encoder().encode(texts)
        return [replace(r, text=t) for r, t in zip(self.route_embeddings(emb, gate_emb), texts)]

    def repair(self, instructions: Sequence[str]) -> list[str]:
        """The instructions as the encoders see them: spelling repaired when the router has a speller."""
        if self.speller is None:
            return list(instructions)
        return [self.speller.correct(t) for t in instructions]

    def route_batch(self, instructions: Sequence[str]) -> list[tuple[str, float]]:
        """(task or "unknown", confidence) for each instruction."""
        return [(r.task, r.confidence) for r in self.route_details(instructions)]

    def route(self, instruction: str) -> tuple[str, float]:
        """(task name or "unknown", confidence) for one instruction."""
        return self.route_batch([instruction])[0]

    def get_encoder(self) -> TextEncoder:
        if self.encoder is None:
            self.encoder = load_encoder(self.encoder_ref, runtime=self.runtime)
        return self.encoder

    def get_gate_encoder(self) -> TextEncoder:
        if self.gate_encoder_ref in (None, self.encoder_ref):
            return self.get_encoder()
        if self.gate_encoder is None:
            self.gate_encoder = load_encoder(self.gate_encoder_ref, runtime=self.runtime)
        return self.gate_encoder

    # ------------------------------------------------------------------ storage
    def save(self, folder: str | Path) -> None:
        """Write router.json, centroids.npy and gate_refs.npy into ``folder`` (encoders are not copied)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        np.save(folder / "centroids.npy", self.centroids)
        if self.gate is not None:
            np.save(folder / "gate_refs.npy", self.gate.refs)
        meta = {
            "format_version": FORMAT_VERSION,
            "tasks": self.tasks,
            "cluster_to_task": [int(i) for i in self.cluster_to_task],
            "encoder_ref": self.encoder_ref,
            "gate_threshold": None if self.gate is None else self.gate.threshold,
            "gate_encoder_ref": self.gate_encoder_ref,
            "runtime": self.runtime,
            "spelling": None if self.speller is None else {"settings": self.speller.settings.as_dict(),
                                                           "vocabulary": dict(sorted(self.speller.vocab.items())),
                                                           "pairs": sorted(map(list, self.speller.pairs))},
            "info": self.info,
        }
        (folder / "router.json").write_text(json.dumps(meta, indent=2) + "\n")

    @classmethod
    def load(cls, folder: str | Path) -> "InstructionRouter":
        """Read a router saved by :meth:`save`. An encoder_ref starting with ./ is inside ``folder``."""
        folder = Path(folder)
        meta_path = folder / "router.json"
        if not meta_path.is_file():
            raise FileNotFoundError(f"no router at {folder} (router.json missing)")
        meta = json.loads(meta_path.read_text())
        if meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"{meta_path}: format_version {meta.get('format_version')} != {FORMAT_VERSION}")

        def ref(r: str | None) -> str | None:
            return str((folder / r).resolve()) if r is not None and r.startswith("./") else r

        gate = None
        if meta["gate_threshold"] is not None:
            gate = InDomainGate(np.load(folder / "gate_refs.npy").astype(np.float32), float(meta["gate_threshold"]))
        speller = None
        if meta.get("spelling"):
            settings = SpellerSettings.from_dict(meta["spelling"]["settings"])
            speller = Speller(meta["spelling"]["vocabulary"], english_words() if settings.keep_english else frozenset(),
                              settings, frozenset(map(tuple, meta["spelling"].get("pairs", []))))
        return cls(
            speller=speller,
            runtime=meta.get("runtime", "torch"),
            tasks=list(meta["tasks"]),
            centroids=np.load(folder / "centroids.npy").astype(np.float32),
            cluster_to_task=np.asarray(meta["cluster_to_task"], dtype=np.int64),
            encoder_ref=ref(meta["encoder_ref"]),
            gate=gate,
            gate_encoder_ref=ref(meta["gate_encoder_ref"]),
            info=dict(meta.get("info", {})),
        )
