"""Build, cache and load fitted routers: ``get_router(encoder=..., finetune=...)``.

A router is fitted once per (encoder identity, instruction set, settings) and stored as a
folder under ``<cache>/lang/routers/`` (``<cache>`` is ``cache_dir``, else
``$SEARCH_POLICY_CACHE``, else ``~/.cache/search-policy``). The folder name carries a SHA-256
of everything that changes the result, so a changed instruction file or setting gets a new
router and an evaluation never refits an existing one. Folders are built under a temporary
name and renamed into place, so a reader never sees half a router.

Building (fine-tuned): cross-validate on the train phrasings to calibrate the rejection
threshold (each fold fine-tunes on the other folds), fine-tune on all train phrasings, embed
them, fit K-Means and the Hungarian mapping. Raw: the same without fine-tuning.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from lang.crossval import cross_validate
from lang.encoders import DEFAULT_ENCODER, TextEncoder, encoder_identity, load_encoder, resolve_encoder
from lang.finetune import FinetuneConfig, finetune
from lang.instructions import TRAIN_PATH, fingerprint, flatten, load_instructions, validate
from lang.router import FORMAT_VERSION, InstructionRouter

CACHE_ENV = "SEARCH_POLICY_CACHE"
_MEMO: dict[str, InstructionRouter] = {}


def default_cache_dir() -> Path:
    """``$SEARCH_POLICY_CACHE`` or ``~/.cache/search-policy``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "search-policy"


@dataclass(frozen=True)
class RouterSettings:
    """Everything besides encoder and instructions that changes a fitted router."""

    finetune: FinetuneConfig | None = FinetuneConfig()  # None: the raw encoder
    seed: int = 0  # K-Means and fold split
    n_init: int = 10  # K-Means restarts
    calibration_folds: int = 3  # CV folds for the rejection threshold
    reject_quantile: float = 0.01  # threshold = this quantile of held-out in-domain confidences

    def __post_init__(self) -> None:
        if not 0 <= self.reject_quantile < 0.5:
            raise ValueError(f"reject_quantile must be in [0, 0.5), got {self.reject_quantile}")
        if self.n_init < 1:
            raise ValueError(f"n_init must be >= 1, got {self.n_init}")

    def as_dict(self) -> dict:
        d = asdict(self)
        d["finetune"] = None if self.finetune is None else asdict(self.finetune)
        return d


def cache_key(encoder_identity: str, instructions: Mapping[str, list[str]], settings: RouterSettings) -> str:
    """SHA-256 over encoder identity, instruction set and settings (and the on-disk format)."""
    material = {"format": FORMAT_VERSION, "encoder": encoder_identity, "instructions": fingerprint(instructions),
                "settings": settings.as_dict()}
    return hashlib.sha256(json.dumps(material, sort_keys=True).encode()).hexdigest()


def router_dir(encoder_name: str, encoder_id: str, instructions: Mapping[str, list[str]],
               settings: RouterSettings, cache_dir: str | Path | None = None) -> Path:
    """Where the router for these inputs lives (whether or not it has been built)."""
    root = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", encoder_name)[:40] or "encoder"
    kind = "raw" if settings.finetune is None else "ft"
    return root / "lang" / "routers" / f"{slug}-{kind}-{cache_key(encoder_id, instructions, settings)[:20]}"


def resolve_settings(finetune: bool, settings: RouterSettings | None) -> RouterSettings:
    """``settings`` (default RouterSettings()) made consistent with ``finetune``."""
    s = settings or RouterSettings()
    if not finetune:
        return replace(s, finetune=None)
    if s.finetune is None:
        return replace(s, finetune=FinetuneConfig(seed=s.seed))
    return s


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def build_router(encoder: TextEncoder, instructions: Mapping[str, list[str]], settings: RouterSettings,
                 folder: Path, log: Callable[[str], None] = _stderr) -> InstructionRouter:
    """Fit a router and write it (with its fine-tuned encoder, if any) into ``folder``."""
    t_start = time.perf_counter()
    log(f"  calibrating the threshold: {settings.calibration_folds}-fold cross-validation on the train phrasings")
    cv = cross_validate(instructions, encoder=encoder, finetune_config=settings.finetune,
                        n_folds=settings.calibration_folds, seed=settings.seed, n_init=settings.n_init, log=log)
    threshold = float(np.quantile(cv.heldout_conf, settings.reject_quantile))
    ft_info = None
    if settings.finetune is None:
        final_encoder, ref = encoder, str(encoder.path) if encoder.name != DEFAULT_ENCODER else encoder.name
    else:
        log("  fine-tuning on all train phrasings")
        ft_info = finetune(instructions, folder / "encoder", encoder=encoder, config=settings.finetune)
        final_encoder, ref = load_encoder(folder / "encoder"), "./encoder"
    texts, labels = flatten(instructions)
    t0 = time.perf_counter()
    emb = final_encoder.encode(texts)
    encode_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    router = InstructionRouter.fit(emb, labels, tasks=list(instructions), encoder_ref=ref, threshold=threshold,
                                   seed=settings.seed, n_init=settings.n_init, encoder=final_encoder)
    fit_s = time.perf_counter() - t0
    router.info.update({
        "encoder": encoder.identity,
        "finetuned": settings.finetune is not None,
        "settings": settings.as_dict(),
        "instructions_sha256": fingerprint(instructions),
        "calibration": {"reject_quantile": settings.reject_quantile, "threshold": threshold,
                        "heldout_n": int(len(cv.heldout_conf)), "heldout_accuracy": cv.mean("heldout_accuracy"),
                        "heldout_conf_min": float(cv.heldout_conf.min()),
                        "heldout_conf_median": float(np.median(cv.heldout_conf)),
                        "heldout_rejected": float(np.mean(cv.heldout_conf < threshold)), "folds": cv.folds},
        "finetune": ft_info,
        "encode_train_seconds": round(encode_s, 3),
        "kmeans_fit_seconds": round(fit_s, 3),
        "build_seconds": round(time.perf_counter() - t_start, 1),
    })
    router.save(folder)
    return router


def get_router(
    encoder: str | os.PathLike | TextEncoder = DEFAULT_ENCODER,
    finetune: bool = True,
    *,
    instructions: str | os.PathLike | Mapping[str, list[str]] = TRAIN_PATH,
    settings: RouterSettings | None = None,
    cache_dir: str | Path | None = None,
    rebuild: bool = False,
    log: Callable[[str], None] = _stderr,
) -> InstructionRouter:
    """The router for ``encoder`` (name or folder) on the train ``instructions``, fine-tuned or
    raw: loaded from the cache, or built there on first use (with a progress message).

    ``settings`` defaults to ``RouterSettings()`` (fine-tuning with the selected defaults); when
    ``finetune`` is False its fine-tuning config is ignored. Within one process the same router
    object is returned for the same inputs.
    """
    if isinstance(instructions, Mapping):
        train = validate(instructions, source="<instructions>", min_per_task=2)
    else:
        train = load_instructions(instructions, min_per_task=2)
    settings = resolve_settings(finetune, settings)
    if isinstance(encoder, TextEncoder):
        name, enc_id = encoder.name, encoder.identity
    else:
        name, enc_id = resolve_encoder(encoder)[0], encoder_identity(encoder)
    folder = router_dir(name, enc_id, train, settings, cache_dir)
    memo_key = str(folder)
    if not rebuild and memo_key in _MEMO:
        return _MEMO[memo_key]
    if rebuild and folder.exists():
        shutil.rmtree(folder)
    if not (folder / "router.json").is_file():
        enc = encoder if isinstance(encoder, TextEncoder) else load_encoder(encoder)
        kind = "fine-tuned" if settings.finetune else "raw"
        log(f"lang: building the {kind} {name} router (first use; cached in {folder})")
        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{folder.name}-", dir=folder.parent))
        try:
            router = build_router(enc, train, settings, tmp, log=log)
            try:
                os.rename(tmp, folder)
            except OSError:  # another process finished first: keep its router
                if not (folder / "router.json").is_file():
                    raise
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        log(f"lang: router built in {router.info['build_seconds']} s, threshold {router.threshold:.4f}")
    router = InstructionRouter.load(folder)
    if isinstance(encoder, TextEncoder) and settings.finetune is None:
        router.encoder = encoder
    _MEMO[memo_key] = router
    return router
