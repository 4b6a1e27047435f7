"""Pick fine-tuning settings by cross-validation on the train phrasings only.

``python -m lang.tools.select [--encoder minilm] [--folds 3] [--out results/lang]`` runs every
candidate in ``CANDIDATES`` (plus the raw encoder as a baseline) through
:func:`lang.crossval.cross_validate` and writes ``finetune_selection.md`` / ``.json``: held-out
routing accuracy, ARI / NMI / silhouette of K-Means on each fold's train part, and fine-tuning
seconds. The chosen candidate (see ``choose``: within one point of the best held-out accuracy,
the highest silhouette) is what ``FinetuneConfig``'s defaults should be; the test set is never
read here. Rows of an earlier run with the same encoder, train set, folds and seed are reused
(``--fresh`` reruns them).
"""

from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from lang.crossval import cross_validate
from lang.encoders import DEFAULT_ENCODER, load_encoder
from lang.finetune import SCALE_BEFORE, FinetuneConfig
from lang.instructions import OOD_TRAIN_PATH, TRAIN_PATH, fingerprint, load_ood, load_train

CANDIDATES: tuple[FinetuneConfig, ...] = (
    FinetuneConfig(loss="batch_all_triplet", lr=2e-5),  # the trainer's default learning rate
    FinetuneConfig(loss="batch_all_triplet", lr=5e-4),
    FinetuneConfig(loss="batch_all_triplet", lr=5e-4, epochs=6),
    FinetuneConfig(loss="batch_hard_soft_margin", lr=1e-3),
    FinetuneConfig(loss="mnrl", lr=2e-4, scale=SCALE_BEFORE),
    FinetuneConfig(loss="mnrl", lr=5e-4, scale=SCALE_BEFORE),
    FinetuneConfig(loss="mnrl_distinct", lr=2e-4, scale=SCALE_BEFORE),
    FinetuneConfig(loss="mnrl_distinct", lr=5e-4, scale=SCALE_BEFORE),
    FinetuneConfig(loss="mnrl_distinct", lr=1e-3, scale=SCALE_BEFORE),
    # a smaller softmax scale (higher temperature) keeps pulling phrasings of a task together after
    # the ranking is right: tighter clusters; too small (2-3) and held-out accuracy drops
    FinetuneConfig(loss="mnrl_distinct", lr=5e-4, scale=10.0),
    FinetuneConfig(loss="mnrl_distinct", lr=5e-4, scale=5.0),
    FinetuneConfig(loss="mnrl_distinct", lr=1e-3, scale=5.0),
    FinetuneConfig(loss="mnrl_distinct", lr=5e-4, scale=3.0),
)
ACCURACY_SLACK = 0.002  # settings this close to the best held-out accuracy (2 of 1000 phrasings) compete on silhouette


def _label(cfg: FinetuneConfig | None) -> str:
    if cfg is None:
        return "raw (no fine-tuning)"
    extra = f", margin {cfg.margin}" if cfg.loss == "batch_all_triplet" else ""
    if cfg.loss.startswith("mnrl") and cfg.scale != SCALE_BEFORE:
        extra += f", scale {cfg.scale:g}"
    return f"{cfg.loss}, lr {cfg.lr:g}, {cfg.epochs:g} epochs{extra}"


def choose(rows: list[dict]) -> dict:
    """The chosen setting: among those whose held-out accuracy is within ``ACCURACY_SLACK`` of the
    best, the highest silhouette (the paper's measure of how well tasks separate), then higher
    accuracy, then fewer fine-tuning seconds. The slack was one point while the train set had 559
    phrasings; routing others' phrasings is what the router is for, so with the 1019 phrasings of
    the wider set it is 0.2 points (two phrasings in a thousand)."""
    best_acc = max(r["cv"]["heldout_accuracy"] for r in rows)
    close = [r for r in rows if r["cv"]["heldout_accuracy"] >= best_acc - ACCURACY_SLACK]
    return min(close, key=lambda r: (-round(r["cv"]["silhouette"], 6), -round(r["cv"]["heldout_accuracy"], 6),
                                     r["cv"]["finetune_seconds"]))


def _reusable(path: Path, encoder_id: str, train_sha: str, folds: int, seed: int,
              ood_sha: str | None = None) -> dict[str, dict]:
    """Rows of an earlier run of the same encoder, train set, folds and seed (and, when given, the same
    out-of-domain sentences, which the last column scores), by their config (JSON)."""
    if not path.is_file():
        return {}
    old = json.loads(path.read_text())
    if (old.get("encoder"), old.get("instructions_sha256"), old.get("n_folds"), old.get("seed")) != \
            (encoder_id, train_sha, folds, seed):
        return {}
    if ood_sha is not None and old.get("ood_sha256") != ood_sha:
        return {}
    return {json.dumps(r["config"], sort_keys=True): r for r in old.get("rows", []) if "cv" in r}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lang.tools.select", description=__doc__.split("\n\n")[0])
    p.add_argument("--encoder", default=DEFAULT_ENCODER, help="'minilm' or a local model folder")
    p.add_argument("--instructions", default=str(TRAIN_PATH))
    p.add_argument("--folds", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="results/lang", help="folder for finetune_selection.md / .json")
    p.add_argument("--limit", type=int, default=None, help="run only the first N candidates (for a quick look)")
    p.add_argument("--fresh", action="store_true", help="rerun every candidate (default: reuse rows of an earlier "
                   "run of the same encoder, train set, folds and seed from the output JSON)")
    a = p.parse_args(argv)
    if a.limit is not None and a.limit < 1:
        p.error(f"--limit must be >= 1, got {a.limit}")
    command = " ".join(["python -m lang.tools.select",
                        *(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))])

    train = load_train(a.instructions)
    ood = load_ood(OOD_TRAIN_PATH)
    encoder = load_encoder(a.encoder)
    candidates: list[FinetuneConfig | None] = [None, *CANDIDATES[: a.limit]]
    out = Path(a.out)
    ood_sha = fingerprint({"ood": list(ood)})
    reuse = {} if a.fresh else _reusable(out / "finetune_selection.json", encoder.identity, fingerprint(train),
                                         a.folds, a.seed, ood_sha)
    rows = []
    for i, cfg in enumerate(candidates):
        key = json.dumps(None if cfg is None else cfg.asdict(), sort_keys=True)
        if key in reuse:
            print(f"[{i + 1}/{len(candidates)}] {_label(cfg)}: reused from the earlier run", file=sys.stderr,
                  flush=True)
            rows.append({**reuse[key], "label": _label(cfg)})
            continue
        print(f"[{i + 1}/{len(candidates)}] {_label(cfg)}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        cv = cross_validate(train, encoder=encoder, finetune_config=cfg, n_folds=a.folds, seed=a.seed,
                            ood_texts=ood, log=lambda m: print(m, file=sys.stderr, flush=True))
        q01 = float(np.quantile(cv.heldout_conf, 0.01))
        summary = cv.summary() | {"heldout_cos_q01": q01, "ood_cos_max": float(cv.ood_conf.max()),
                                  "ood_over_q01": float(np.mean(cv.ood_conf >= q01))}
        rows.append({"label": _label(cfg), "config": None if cfg is None else cfg.asdict(), "cv": summary,
                     "folds": cv.folds, "heldout_errors": cv.heldout_errors,
                     "seconds": round(time.perf_counter() - t0, 1)})
    tuned = [r for r in rows if r["config"] is not None]
    best = choose(tuned)
    for r in rows:  # keep the JSON small: misrouted phrasings only for the chosen setting
        if "heldout_errors" in r:
            r["n_heldout_errors"] = len(r["heldout_errors"])
        if r is not best:
            r.pop("heldout_errors", None)
    if "heldout_errors" not in best:  # chosen from a reused row without its errors: rerun it
        cfg = FinetuneConfig.from_dict(best["config"])
        cv = cross_validate(train, encoder=encoder, finetune_config=cfg, n_folds=a.folds, seed=a.seed, ood_texts=ood)
        best["heldout_errors"] = cv.heldout_errors
        best["n_heldout_errors"] = len(cv.heldout_errors)
    out.mkdir(parents=True, exist_ok=True)
    payload = {"command": command, "encoder": encoder.identity, "instructions_sha256": fingerprint(train),
               "ood_sha256": ood_sha,
               "n_folds": a.folds, "seed": a.seed, "machine": platform.platform(), "rows": rows, "best": best["label"],
               "best_config": best["config"]}
    (out / "finetune_selection.json").write_text(json.dumps(payload, indent=2) + "\n")
    lines = [
        "# Fine-tuning settings, chosen by cross-validation on the train phrasings",
        "",
        f"Command: `{command}`  ",
        f"Encoder: `{encoder.identity}`; train set `{Path(a.instructions).name}` "
        f"(sha256 {fingerprint(train)[:12]}, {sum(map(len, train.values()))} phrasings), {a.folds}-fold CV per task, "
        f"seed {a.seed}. The test set is not read.",
        "",
        "Each fold: fine-tune on the other folds, fit K-Means (k = 34) on them, route the held-out fold.",
        "ARI / NMI / silhouette (Euclidean) are of K-Means on the fold's own train part; all numbers are fold means.",
        "The last two columns use the fold routers' cosine to the nearest centroid: its 1 % quantile over held-out",
        f"train phrasings, and the share of the {len(ood)} out-of-domain train sentences (ood_train.json) scoring at",
        "least that much, i.e. how badly that cosine would tell unrelated sentences from real ones.",
        "",
        "| setting | held-out routing acc | ARI | NMI | silhouette | fine-tune s / fold | held-out cos 1 % q | "
        "OOD-train >= it |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        s = r["cv"]
        mark = " **(chosen)**" if r is best else ""
        lines.append(f"| {r['label']}{mark} | {s['heldout_accuracy']:.3f} | {s['ari']:.3f} | {s['nmi']:.3f} | "
                     f"{s['silhouette']:.3f} | {s['finetune_seconds']:.1f} | {s['heldout_cos_q01']:.3f} | "
                     f"{s['ood_over_q01']:.2f} |")
    lines += ["", f"Chosen: {best['label']} (among the settings within {100 * ACCURACY_SLACK:g} points of the best "
              "held-out accuracy, the highest silhouette; then accuracy, then time).", "",
              f"Held-out train phrasings the chosen setting misroutes ({len(best['heldout_errors'])}):", ""]
    lines += [f"- \"{e['instruction']}\" ({e['task']}) -> {e['routed']}" for e in best["heldout_errors"]]
    lines.append("")
    (out / "finetune_selection.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
