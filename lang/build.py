"""Build, cache and load fitted routers: ``get_router(encoder=..., finetune=...)``.

A router is fitted once per (encoder identity, instruction set, settings) and stored as a
folder under ``<cache>/lang/routers/`` (``<cache>`` is ``cache_dir``, else
``$SEARCH_POLICY_CACHE``, else ``~/.cache/search-policy``). The folder name carries a SHA-256
of everything that changes the result, so a changed instruction file or setting gets a new
router and an evaluation never refits an existing one. Folders are built under a temporary
name and renamed into place, so a reader never sees half a router.

Building: fine-tune on all train phrasings (unless raw), embed them, calibrate the in-domain gate
(lang.gate; in the routing encoder's space by default, else the base encoder's), fit K-Means and
the Hungarian mapping.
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
from typing import Callable, Mapping, Sequence

import numpy as np

from lang.encoders import (DEFAULT_ENCODER, ENCODERS, RUNTIMES, TextEncoder, encoder_identity, load_encoder,
                           resolve_encoder)
from lang.finetune import FinetuneConfig, finetune
from lang.gate import InDomainGate, calibrate_threshold, fold_ids, leave_fold_out_scores, nearest_similarity
from lang.instructions import OOD_TRAIN_PATH, TRAIN_PATH, fingerprint, flatten, load_instructions, load_ood, validate
from lang.router import FORMAT_VERSION, InstructionRouter
from lang.spelling import Speller, SpellerSettings

_MEMO: dict[str, InstructionRouter] = {}


def default_cache_dir() -> Path:
    """The project's cache folder, ``sim.cache.cache_dir()``: ``$SEARCH_POLICY_CACHE`` or ``~/.cache/search-policy``."""
    from sim.cache import cache_dir

    return cache_dir()


GATE_CALIBRATIONS = ("clean", "typed")
GATE_SPACES = ("routing", "base")
TYPED_CALIBRATION_SEED = 2000  # lang.typos seed of the typed calibration phrasings (held-out sets use 0)


@dataclass(frozen=True)
class RouterSettings:
    """Everything besides encoder and instruction sets that changes a fitted router."""

    finetune: FinetuneConfig | None = FinetuneConfig()  # None: route with the raw encoder
    seed: int = 0  # K-Means and the gate's fold split
    n_init: int = 10  # K-Means restarts
    gate_folds: int = 3  # leave-fold-out in-domain scores for the gate's threshold
    #: the gate's embedding space: "routing" (the encoder that routes: one encoder pass per instruction)
    #: or "base" (the encoder as shipped: a second pass when the router is fine-tuned)
    gate_space: str = "routing"
    gate_rule: str = "ood_rate"  # lang.gate.calibrate_threshold's rule
    gate_ood_rate: float = 0.15  # the rule "ood_rate"'s share of ood_train accepted
    #: spelling repair before routing (lang.spelling; None: route the text as typed): nearest train words
    #: with their word pairs as context, English words corrected too (results/lang/typo_selection.md, stage 2)
    spelling: SpellerSettings | None = SpellerSettings(keep_english=False)
    #: the gate's in-domain calibration scores: "clean" (the train phrasings, leave-fold-out) or
    #: "typed" (also the same phrasings with 1 and 2 typing errors of every kind, repaired)
    gate_calibration: str = "clean"
    #: the encoders' runtime (lang.encoders.RUNTIMES) for every embedding the router is fitted on and
    #: routes with; fine-tuning runs on torch. "onnx" (torch's embeddings within 1e-5): about 5 ms per
    #: encoder pass on one core; "onnx-int8": about half
    runtime: str = "onnx"

    def __post_init__(self) -> None:
        from lang.gate import GATE_RULES

        if self.gate_rule not in GATE_RULES:
            raise ValueError(f"unknown gate_rule {self.gate_rule!r}; choose one of: {', '.join(GATE_RULES)}")
        if self.n_init < 1:
            raise ValueError(f"n_init must be >= 1, got {self.n_init}")
        if self.gate_folds < 2:
            raise ValueError(f"gate_folds must be >= 2, got {self.gate_folds}")
        if self.runtime not in RUNTIMES:
            raise ValueError(f"unknown runtime {self.runtime!r}; choose one of: {', '.join(RUNTIMES)}")
        if self.gate_space not in GATE_SPACES:
            raise ValueError(f"unknown gate_space {self.gate_space!r}; choose one of: {', '.join(GATE_SPACES)}")
        if not 0.0 < self.gate_ood_rate < 1.0:
            raise ValueError(f"gate_ood_rate must be between 0 and 1, got {self.gate_ood_rate!r}")
        if self.gate_calibration not in GATE_CALIBRATIONS:
            raise ValueError(f"unknown gate_calibration {self.gate_calibration!r}; choose one of: "
                             f"{', '.join(GATE_CALIBRATIONS)}")

    def as_dict(self) -> dict:
        d = asdict(self)
        d["finetune"] = None if self.finetune is None else self.finetune.asdict()
        d["spelling"] = None if self.spelling is None else self.spelling.as_dict()
        return d


def cache_key(encoder_identity: str, instructions: Mapping[str, list[str]], settings: RouterSettings,
              ood_train: Sequence[str] = ()) -> str:
    """SHA-256 over encoder identity, instruction sets and settings (and the on-disk format)."""
    material = {"format": FORMAT_VERSION, "encoder": encoder_identity, "instructions": fingerprint(instructions),
                "ood_train": fingerprint({"ood": list(ood_train)}), "settings": settings.as_dict()}
    return hashlib.sha256(json.dumps(material, sort_keys=True).encode()).hexdigest()


def router_dir(encoder_name: str, encoder_id: str, instructions: Mapping[str, list[str]],
               settings: RouterSettings, cache_dir: str | Path | None = None,
               ood_train: Sequence[str] | None = None) -> Path:
    """Where the router for these inputs lives (whether or not it has been built); ``ood_train``
    defaults to the shipped ood_train.json."""
    ood_train = load_ood(OOD_TRAIN_PATH) if ood_train is None else ood_train
    root = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", encoder_name)[:40] or "encoder"
    kind = "raw" if settings.finetune is None else "ft"
    return root / "lang" / "routers" / f"{slug}-{kind}-{cache_key(encoder_id, instructions, settings, ood_train)[:20]}"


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


def build_router(encoder: TextEncoder, instructions: Mapping[str, list[str]], ood_train: Sequence[str],
                 settings: RouterSettings, folder: Path, log: Callable[[str], None] = _stderr) -> InstructionRouter:
    """Fit a router and write it (with its fine-tuned encoder, if any) into ``folder``."""
    t_start = time.perf_counter()
    texts, labels = flatten(instructions)
    base_ref = encoder.name if encoder.name in ENCODERS and encoder.path == resolve_encoder(encoder.name)[1] \
        else str(encoder.path)
    # every embedding with the runtime the router will route with (fine-tuning itself runs on torch)
    base = encoder if encoder.runtime == settings.runtime else load_encoder(encoder.path, runtime=settings.runtime)
    base_emb = base_encode_s = None
    if settings.finetune is None or settings.gate_space == "base":
        t0 = time.perf_counter()
        base_emb = base.encode(texts)
        base_encode_s = time.perf_counter() - t0
    speller = None if settings.spelling is None else Speller.from_instructions(instructions, settings.spelling)
    repair = (lambda xs: list(xs)) if speller is None else (lambda xs: [speller.correct(x) for x in xs])
    ft_info = None
    if settings.finetune is None:
        final_encoder, ref, emb, encode_s = base, base_ref, base_emb, base_encode_s
    else:
        log(f"  fine-tuning on {len(texts)} train phrasings ({settings.finetune.loss}, lr {settings.finetune.lr:g}, "
            f"{settings.finetune.epochs:g} epochs)")
        ft_info = finetune(instructions, folder / "encoder", encoder=encoder, config=settings.finetune)
        final_encoder, ref = load_encoder(folder / "encoder", runtime=settings.runtime), "./encoder"
        t0 = time.perf_counter()
        emb = final_encoder.encode(texts)
        encode_s = time.perf_counter() - t0
    # the gate: nearest train phrasing in its space, threshold from train-side data only
    gate_encoder, gate_ref, gate_emb = ((final_encoder, ref, emb) if settings.gate_space == "routing"
                                        else (base, base_ref, base_emb))
    folds = fold_ids(instructions, settings.gate_folds, settings.seed)
    in_scores = leave_fold_out_scores(gate_emb, folds)
    if settings.gate_calibration == "typed":  # mistyped phrasings, repaired, against the other folds
        from lang.typos import KINDS, corrupt

        typed = [(corrupt(t, k, n, seed=TYPED_CALIBRATION_SEED), i) for i, t in enumerate(texts)
                 for k in KINDS for n in (1, 2)]
        sims = gate_encoder.encode(repair(t for t, _ in typed)) @ gate_emb.T
        rows = folds[[i for _, i in typed]]
        sims[rows[:, None] == folds[None, :]] = -np.inf
        in_scores = np.concatenate([in_scores, sims.max(axis=1)])
    ood_scores = nearest_similarity(gate_encoder.encode(repair(ood_train)), gate_emb)
    calibration = calibrate_threshold(in_scores, ood_scores, settings.gate_rule, ood_rate=settings.gate_ood_rate)
    gate = InDomainGate(gate_emb, calibration["threshold"])
    log(f"  gate threshold {gate.threshold:.4f} ({settings.gate_space} space; in-domain min "
        f"{calibration['in_domain_min']:.4f}, out-of-domain max {calibration['ood_max']:.4f})")
    t0 = time.perf_counter()
    router = InstructionRouter.fit(emb, labels, tasks=list(instructions), encoder_ref=ref, gate=gate,
                                   gate_encoder_ref=gate_ref, seed=settings.seed, n_init=settings.n_init,
                                   encoder=final_encoder)
    router.speller = speller
    router.runtime = settings.runtime
    fit_s = time.perf_counter() - t0
    router.info.update({
        "encoder": encoder.identity,
        "finetuned": settings.finetune is not None,
        "settings": settings.as_dict(),
        "instructions_sha256": fingerprint(instructions),
        "n_ood_train": len(ood_train),
        "gate_calibration": calibration,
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
    ood_train: str | os.PathLike | Sequence[str] = OOD_TRAIN_PATH,
    settings: RouterSettings | None = None,
    cache_dir: str | Path | None = None,
    rebuild: bool = False,
    log: Callable[[str], None] = _stderr,
) -> InstructionRouter:
    """The router for ``encoder`` (name or folder) on the train ``instructions``, fine-tuned or
    raw: loaded from the cache, or built there on first use (with a progress message).
    ``ood_train`` (a JSON list file, or the sentences) calibrates the unknown-instruction gate.

    ``settings`` defaults to ``RouterSettings()`` (fine-tuning with the selected defaults); when
    ``finetune`` is False its fine-tuning config is ignored. Within one process the same router
    object is returned for the same inputs.
    """
    if isinstance(instructions, Mapping):
        train = validate(instructions, source="<instructions>", min_per_task=2)
    else:
        train = load_instructions(instructions, min_per_task=2)
    ood = load_ood(ood_train) if isinstance(ood_train, (str, os.PathLike)) else list(ood_train)
    settings = resolve_settings(finetune, settings)
    if isinstance(encoder, TextEncoder):
        name, enc_id = encoder.name, encoder.identity
    else:
        name, enc_id = resolve_encoder(encoder)[0], encoder_identity(encoder)
    folder = router_dir(name, enc_id, train, settings, cache_dir, ood)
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
            router = build_router(enc, train, ood, settings, tmp, log=log)
            try:
                os.rename(tmp, folder)
            except OSError:  # another process finished first: keep its router
                if not (folder / "router.json").is_file():
                    raise
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        log(f"lang: router built in {router.info['build_seconds']} s")
    router = InstructionRouter.load(folder)
    if isinstance(encoder, TextEncoder) and settings.finetune is None and encoder.runtime == settings.runtime:
        router.encoder = encoder
    _MEMO[memo_key] = router
    return router
