"""The clustering report: ``python -m lang.report [--encoder minilm] [--encoder PATH] ...``.

For each encoder, raw and fine-tuned: K-Means (k = number of tasks) on the train embeddings and
its silhouette / ARI / NMI against the task labels, routing accuracy on train and on the
held-out test set (a rejected "unknown" counts as wrong), the calibrated rejection threshold and
the share of out-of-domain probes it rejects, encode / fit / fine-tune times, and PCA plots of
train and test embeddings coloured by task. Writes ``clustering.md``, ``clustering.json`` and
``pca_<encoder>_<raw|finetuned>.png`` into ``--out`` (default results/lang), beside the paper's
numbers (GTE-base fine-tuned: silhouette 0.943, ARI 1.0, NMI 1.0).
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

from lang.build import RouterSettings, get_router
from lang.encoders import DEFAULT_ENCODER
from lang.instructions import OOD_PATH, TEST_PATH, TRAIN_PATH, check_disjoint, flatten, load_instructions, load_ood
from lang.metrics import accuracy, clustering_scores
from lang.router import UNKNOWN, nearest_centroid

PAPER = {"silhouette": 0.943, "ari": 1.0, "nmi": 1.0}


def evaluate(router, train: dict, test: dict, ood: list[str]) -> tuple[dict, dict]:
    """Numbers for one router, and the embeddings (for plots)."""
    enc = router.get_encoder()
    texts, labels = flatten(train)
    ttexts, tlabels = flatten(test)
    t0 = time.perf_counter()
    emb = enc.encode(texts)
    enc_s = time.perf_counter() - t0
    temb, oemb = enc.encode(ttexts), enc.encode(ood)
    ids, _ = nearest_centroid(emb, router.centroids)
    tids, _ = nearest_centroid(temb, router.centroids)
    train_routed = router.route_embeddings(emb)
    test_routed = router.route_embeddings(temb)
    ood_routed = router.route_embeddings(oemb)
    test_pred_nothr, test_conf = router.assign(temb)
    info = router.info
    row = {
        "encoder": info.get("encoder"),
        "finetuned": info.get("finetuned"),
        "train": {"n": len(texts), **clustering_scores(emb, ids, labels),
                  "routing_accuracy": accuracy([t for t, _ in train_routed], labels)},
        "test": {"n": len(ttexts), **{k: v for k, v in clustering_scores(temb, tids, tlabels).items()
                                      if k in ("ari", "nmi")},
                 "routing_accuracy": accuracy([t for t, _ in test_routed], tlabels),
                 "routing_accuracy_no_threshold": accuracy(test_pred_nothr, tlabels),
                 "rejected": float(np.mean([t == UNKNOWN for t, _ in test_routed])),
                 "conf_min": float(test_conf.min()),
                 "errors": [{"instruction": x, "task": y, "routed": p, "confidence": round(c, 4)}
                            for x, y, (p, c) in zip(ttexts, tlabels, test_routed) if p != y]},
        "ood": {"n": len(ood), "rejected": float(np.mean([t == UNKNOWN for t, _ in ood_routed])),
                "conf_max": float(max(c for _, c in ood_routed)),
                "accepted": [{"instruction": x, "routed": p, "confidence": round(c, 4)}
                             for x, (p, c) in zip(ood, ood_routed) if p != UNKNOWN]},
        "threshold": router.threshold,
        "calibration": {k: v for k, v in info.get("calibration", {}).items() if k != "folds"},
        "times": {"encode_train_seconds": round(enc_s, 3), "encode_ms_per_sentence": round(1000 * enc_s / len(texts), 3),
                  "kmeans_fit_seconds": info.get("kmeans_fit_seconds"), "router_build_seconds": info.get("build_seconds"),
                  "finetune_seconds": (info.get("finetune") or {}).get("train_seconds")},
        "finetune": (info.get("settings") or {}).get("finetune"),
    }
    return row, {"train": emb, "train_labels": labels, "test": temb, "test_labels": tlabels}


def plot_pca(emb: dict, tasks: list[str], title: str, path: Path) -> None:
    """Two panels (train, test) of the embeddings projected on the train set's 2 principal axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.decomposition import PCA

    pca = PCA(n_components=2, random_state=0).fit(emb["train"])
    cmap = [*plt.get_cmap("tab20").colors, *plt.get_cmap("tab20b").colors, *plt.get_cmap("Dark2").colors]
    colour = {t: cmap[i % len(cmap)] for i, t in enumerate(tasks)}
    markers = "osD^v<>P*X"
    fig, axes = plt.subplots(1, 2, figsize=(15, 6.5), sharex=True, sharey=True)
    for ax, part in zip(axes, ("train", "test")):
        xy = pca.transform(emb[part])
        labels = np.array(emb[f"{part}_labels"])
        for i, t in enumerate(tasks):
            m = labels == t
            ax.scatter(xy[m, 0], xy[m, 1], s=18 if part == "train" else 30, color=colour[t],
                       marker=markers[i % len(markers)], label=t, alpha=0.85, linewidths=0)
        ax.set_title(f"{part} ({len(labels)} phrasings)")
        ax.set_xlabel("PC 1")
    axes[0].set_ylabel("PC 2")
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="center right", fontsize=7, ncol=1, frameon=False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0, 0.84, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _f(x) -> str:
    return "n/a" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.3f}"


def write_markdown(rows: list[dict], command: str, out: Path, meta: dict) -> None:
    L = ["# Instruction clustering and routing", "", f"Command: `{command}`  ", f"Machine: {meta['machine']}, "
         f"torch threads 1. Train {meta['n_train']} phrasings, test {meta['n_test']} (held out, never fitted or tuned "
         f"on), {meta['n_ood']} out-of-domain probes, {meta['n_tasks']} tasks, K-Means k = {meta['n_tasks']}.", "",
         "Train: K-Means on the train embeddings, scored against the task labels. Test: routing accuracy of held-out "
         "phrasings (an `unknown` counts as wrong). OOD rejected: share of unrelated sentences routed to `unknown`. "
         "Silhouette: of the K-Means clusters, Euclidean (scikit-learn's default; cosine in the JSON).", "",
         "| encoder | silhouette | ARI | NMI | train routing acc | test routing acc | test acc, no threshold | "
         "threshold | OOD rejected |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r['name']} | {_f(r['train']['silhouette'])} | {_f(r['train']['ari'])} | {_f(r['train']['nmi'])} | "
                 f"{_f(r['train']['routing_accuracy'])} | {_f(r['test']['routing_accuracy'])} | "
                 f"{_f(r['test']['routing_accuracy_no_threshold'])} | {r['threshold']:.4f} | {_f(r['ood']['rejected'])} |")
    L.append(f"| paper (GTE-base, fine-tuned) | {PAPER['silhouette']} | {PAPER['ari']} | {PAPER['nmi']} | | | | | |")
    L += ["", "## Calibration and times", "",
          "The threshold is the q-quantile of held-out confidences in cross-validation over the train phrasings "
          "(each fold fine-tuned and clustered without its held-out part); the test set plays no part.", "",
          "| encoder | q | CV held-out acc | CV held-out rejected | test rejected | max OOD confidence | "
          "fine-tune s | router build s | K-Means fit s | encode ms / sentence |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c, t = r["calibration"], r["times"]
        ft = "n/a" if t["finetune_seconds"] is None else f"{t['finetune_seconds']:.1f}"
        L.append(f"| {r['name']} | {c.get('reject_quantile')} | {_f(c.get('heldout_accuracy'))} | "
                 f"{_f(c.get('heldout_rejected'))} | {_f(r['test']['rejected'])} | {r['ood']['conf_max']:.4f} | {ft} | "
                 f"{t['router_build_seconds']} | {t['kmeans_fit_seconds']} | {t['encode_ms_per_sentence']} |")
    for r in rows:
        if r["finetune"]:
            L += ["", f"Fine-tuning of {r['name']}: `{json.dumps(r['finetune'])}` (chosen by "
                  "cross-validation on train only, see finetune_selection.md)."]
            break
    L += ["", "## Misrouted test phrasings and accepted OOD probes", ""]
    for r in rows:
        L.append(f"**{r['name']}**: {len(r['test']['errors'])} of {r['test']['n']} test phrasings misrouted, "
                 f"{len(r['ood']['accepted'])} of {r['ood']['n']} OOD probes accepted.")
        L.append("")
        for e in r["test"]["errors"][:40]:
            L.append(f"- \"{e['instruction']}\" ({e['task']}) -> {e['routed']} ({e['confidence']:.3f})")
        for e in r["ood"]["accepted"][:20]:
            L.append(f"- OOD \"{e['instruction']}\" -> {e['routed']} ({e['confidence']:.3f})")
        L.append("")
    L += ["## Plots", "", "PCA of the train embeddings (axes fitted on train), train and test phrasings coloured by task:", ""]
    for r in rows:
        L.append(f"- {r['name']}: [{r['plot']}]({r['plot']})")
    (out / "clustering.md").write_text("\n".join(L) + "\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lang.report", description=__doc__.split("\n\n")[0])
    p.add_argument("--encoder", action="append", default=None,
                   help="encoder name or local folder; repeat for several (default: minilm)")
    p.add_argument("--variants", default="raw,finetuned", help="comma list of raw, finetuned (default both)")
    p.add_argument("--train", default=str(TRAIN_PATH))
    p.add_argument("--test", default=str(TEST_PATH))
    p.add_argument("--ood", default=str(OOD_PATH))
    p.add_argument("--out", default="results/lang")
    p.add_argument("--cache-dir", default=None)
    p.add_argument("--rebuild", action="store_true", help="refit routers even if cached (times then are this run's)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    command = "python -m lang.report " + " ".join(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))
    variants = [v.strip() for v in a.variants.split(",") if v.strip()]
    bad = sorted(set(variants) - {"raw", "finetuned"})
    if bad:
        p.error(f"unknown variants {bad}; choose from: raw, finetuned")
    train = load_instructions(a.train, min_per_task=2)
    test = load_instructions(a.test, min_per_task=1, tasks=list(train))
    check_disjoint(train, test)
    ood = load_ood(a.ood)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for enc in a.encoder or [DEFAULT_ENCODER]:
        for v in variants:
            router = get_router(enc, v == "finetuned", instructions=train, settings=RouterSettings(seed=a.seed),
                                cache_dir=a.cache_dir, rebuild=a.rebuild)
            row, emb = evaluate(router, train, test, ood)
            short = Path(enc).name if enc != DEFAULT_ENCODER else enc
            row["name"] = f"{short} {'fine-tuned' if v == 'finetuned' else 'raw'}"
            row["plot"] = f"pca_{short}_{v}.png"
            plot_pca(emb, list(train), f"{row['name']}: PCA of train and test embeddings", out / row["plot"])
            rows.append(row)
            print(f"{row['name']}: ARI {row['train']['ari']:.3f} NMI {row['train']['nmi']:.3f} silhouette "
                  f"{row['train']['silhouette']:.3f} test acc {row['test']['routing_accuracy']:.3f} "
                  f"OOD rejected {row['ood']['rejected']:.2f}", file=sys.stderr)
    meta = {"machine": platform.platform(), "n_train": sum(map(len, train.values())),
            "n_test": sum(map(len, test.values())), "n_ood": len(ood), "n_tasks": len(train)}
    (out / "clustering.json").write_text(json.dumps({"command": command, **meta, "paper": PAPER, "rows": rows},
                                                    indent=2) + "\n")
    write_markdown(rows, command, out, meta)
    print(f"wrote {out / 'clustering.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
