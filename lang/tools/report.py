"""The clustering report: ``python -m lang.tools.report [--encoder minilm] [--encoder PATH] ...``.

For each encoder, raw and fine-tuned: K-Means (k = number of tasks) on the train embeddings and
its silhouette / ARI / NMI against the task labels, routing accuracy on train and on the
held-out test set (a rejected "unknown" counts as wrong), the calibrated rejection threshold and
the share of out-of-domain probes its gate rejects, encode / fit / fine-tune times, and PCA plots of
train and test embeddings coloured by task. Writes ``clustering.md``, ``clustering.json`` and
``pca_<encoder>_<raw|finetuned>.png`` into ``--out`` (default results), beside the paper's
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
from lang.instructions import (DEV_PATH, OOD_HELDOUT_PATH, OOD_PATH, OOD_TRAIN_PATH, TEST_FRESH_PATH, TEST_PATH,
                               TRAIN_PATH, check_disjoint, flatten, load_fresh, load_instructions, load_ood,
                               load_ood_kinds, normalize)
from lang.metrics import accuracy, clustering_scores
from lang.router import UNKNOWN, nearest_centroid

PAPER = {"silhouette": 0.943, "ari": 1.0, "nmi": 1.0}


def wilson(k: int, n: int) -> list[float]:
    """95 % Wilson score interval of k successes in n (statsmodels)."""
    if n == 0:
        return [0.0, 1.0]
    from statsmodels.stats.proportion import proportion_confint

    return [float(v) for v in proportion_confint(k, n, alpha=0.05, method="wilson")]


def held_out_set(router, sets: dict[str, dict]) -> dict:
    """Routing of a held-out test set: accuracy with its 95 % interval, rotations and lifts (the
    directions and locations users name), rejections, misrouted phrasings and confusion pairs."""
    from collections import Counter

    out = {}
    for name, data in sets.items():
        texts, labels = flatten(data)
        details = router.route_details(texts)
        routes = [(d.task, d.confidence) for d in details]
        ok = [r[0] == y for r, y in zip(routes, labels)]
        no_gate = sum(d.cluster_task == y for d, y in zip(details, labels))
        group = lambda prefix: [o for o, y in zip(ok, labels) if y.startswith(prefix)]  # noqa: E731
        rot, lift = group("rotate_"), group("lift_")
        pairs = Counter((y, r[0]) for r, y in zip(routes, labels) if r[0] != y)
        out[name] = {"n": len(texts), "correct": sum(ok), "accuracy": sum(ok) / len(ok),
                     "ci95": wilson(sum(ok), len(ok)), "accuracy_no_gate": no_gate / len(ok),
                     "ci95_no_gate": wilson(no_gate, len(ok)),
                     "rotations": [sum(rot), len(rot)], "lifts": [sum(lift), len(lift)],
                     "rejected": sum(r[0] == UNKNOWN for r in routes),
                     "errors": [{"instruction": x, "task": y, "routed": r[0], "confidence": round(float(r[1]), 4)}
                                for x, y, r in zip(texts, labels, routes) if r[0] != y],
                     "confusions": [{"task": t, "routed": g, "n": n} for (t, g), n in pairs.most_common()]}
    return out


def gate_rates(router, in_domain: list[str], ood: list[str], kinds: list[str]) -> dict:
    """The gate on held-out sentences: in-domain rejected (false rejects) and out-of-domain accepted
    (false accepts), overall and per kind, with 95 % intervals."""
    from collections import defaultdict

    in_routes = router.route_batch(in_domain)
    ood_routes = router.route_batch(ood)
    fr = sum(r[0] == UNKNOWN for r in in_routes)
    acc = [r[0] != UNKNOWN for r in ood_routes]
    per: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for a, k in zip(acc, kinds):
        per[k][0] += int(a)
        per[k][1] += 1
    return {"threshold": router.threshold,
            "false_reject": {"n": len(in_domain), "rejected": fr, "rate": fr / len(in_domain),
                             "ci95": wilson(fr, len(in_domain))},
            "false_accept": {"n": len(ood), "accepted": sum(acc), "rate": sum(acc) / len(ood),
                             "ci95": wilson(sum(acc), len(ood)),
                             "per_kind": {k: {"accepted": v[0], "n": v[1]} for k, v in sorted(per.items())},
                             "sentences": [{"instruction": x, "kind": k, "routed": r[0],
                                            "confidence": round(float(r[1]), 4)}
                                           for x, k, r in zip(ood, kinds, ood_routes) if r[0] != UNKNOWN]},
            "in_domain_conf_min": float(min(r[1] for r in in_routes)),
            "ood_conf_max": float(max(r[1] for r in ood_routes))}


VARIANTS = {"raw": "raw", "finetuned": "fine-tuned", "plain": "fine-tuned, no spelling repair"}
ERRORS = (1, 2, 3)
TYPO_SEED = 0  # the seed that defines the mistyped held-out sets (cross-validation uses 1000 + fold)


def mistyped_sets(router, sets: dict[str, dict]) -> dict:
    """Accuracy (gate on; an ``unknown`` counts as wrong) and rejections on each base set corrupted
    with 1, 2 and 3 errors of each kind (lang.typos, seed ``TYPO_SEED``), with 95 % Wilson intervals;
    and pooled over the kinds per number of errors."""
    from lang.typos import KINDS, corrupted_set

    out: dict = {}
    for name, data in sets.items():
        cells, pooled = {}, {n: [0, 0, 0] for n in ERRORS}
        for kind in KINDS:
            for n in ERRORS:
                texts, labels = flatten(corrupted_set(data, kind, n, seed=TYPO_SEED))
                routes = router.route_batch(texts)
                k = sum(r[0] == y for r, y in zip(routes, labels))
                rej = sum(r[0] == UNKNOWN for r in routes)
                cells[f"{kind}:{n}"] = {"n": len(texts), "correct": k, "accuracy": k / len(texts),
                                        "ci95": wilson(k, len(texts)), "rejected": rej,
                                        "errors": [{"instruction": x, "task": y, "routed": r[0]}
                                                   for x, y, r in zip(texts, labels, routes) if r[0] != y][:20]}
                pooled[n][0] += k
                pooled[n][1] += len(texts)
                pooled[n][2] += rej
        out[name] = {"cells": cells, "per_errors": {
            str(n): {"n": v[1], "correct": v[0], "accuracy": v[0] / v[1], "ci95": wilson(v[0], v[1]), "rejected": v[2]}
            for n, v in pooled.items()}}
    return out


def fresh_set(router, data: dict, typos: dict) -> dict:
    """The fresh held-out set, all of it and split by whether its writer typed errors into a phrasing."""
    texts, labels = flatten(data)
    counts = [c for t in data for c in typos[t]]
    routes = router.route_details(texts)
    out = {}
    for part, keep in (("all", lambda c: True), ("clean", lambda c: c == 0), ("with typos", lambda c: c > 0)):
        idx = [i for i, c in enumerate(counts) if keep(c)]
        k = sum(routes[i].task == labels[i] for i in idx)
        out[part] = {"n": len(idx), "correct": k, "accuracy": k / max(len(idx), 1), "ci95": wilson(k, len(idx)),
                     "rejected": sum(routes[i].task == UNKNOWN for i in idx)}
    out["errors"] = [{"instruction": texts[i], "repaired": routes[i].text, "task": labels[i], "routed": routes[i].task,
                      "confidence": round(routes[i].confidence, 4)}
                     for i in range(len(texts)) if routes[i].task != labels[i]]
    return out


def routing_time(router, sentences: list[str], repeats: int = 3) -> dict:
    """Milliseconds per instruction routed one at a time (``route``), this process (torch on one
    thread): p50 / p95 over ``sentences`` x ``repeats``, and the spelling repair's share."""
    router.route(sentences[0])  # load the encoders
    per, rep = [], []
    for _ in range(repeats):
        for s in sentences:
            t0 = time.perf_counter()
            router.route(s)
            per.append(1000 * (time.perf_counter() - t0))
            if router.speller is not None:
                router.speller.cache_clear()
            t0 = time.perf_counter()
            router.repair([s])
            rep.append(1000 * (time.perf_counter() - t0))
    return {"n": len(per), "p50_ms": float(np.percentile(per, 50)), "p95_ms": float(np.percentile(per, 95)),
            "repair_p50_ms": float(np.percentile(rep, 50))}


def evaluate(router, train: dict, test: dict, ood: list[str]) -> tuple[dict, dict]:
    """Numbers for one router, and the routing-space embeddings (for plots)."""
    enc, gate_enc = router.get_encoder(), router.get_gate_encoder()
    texts, labels = flatten(train)
    ttexts, tlabels = flatten(test)
    t0 = time.perf_counter()
    emb = enc.encode(texts)
    enc_s = time.perf_counter() - t0
    rtexts, rood = router.repair(ttexts), router.repair(ood)  # what the router encodes (spelling repaired)
    temb, oemb = enc.encode(rtexts), enc.encode(rood)
    if gate_enc is enc:
        gate = (emb, temb, oemb)
    else:
        gate = (gate_enc.encode(texts), gate_enc.encode(rtexts), gate_enc.encode(rood))
    ids, _ = nearest_centroid(emb, router.centroids)
    tids, _ = nearest_centroid(temb, router.centroids)
    train_routes = router.route_embeddings(emb, gate[0])
    test_routes = router.route_embeddings(temb, gate[1])
    ood_routes = router.route_embeddings(oemb, gate[2])
    info = router.info
    row = {
        "encoder": info.get("encoder"),
        "finetuned": info.get("finetuned"),
        "train": {"n": len(texts), **clustering_scores(emb, ids, labels),
                  "routing_accuracy": accuracy([r.task for r in train_routes], labels)},
        "test": {"n": len(ttexts), **{k: v for k, v in clustering_scores(temb, tids, tlabels).items()
                                      if k in ("silhouette", "ari", "nmi")},
                 "routing_accuracy": accuracy([r.task for r in test_routes], tlabels),
                 "routing_accuracy_no_gate": accuracy([r.cluster_task for r in test_routes], tlabels),
                 "rejected": float(np.mean([r.task == UNKNOWN for r in test_routes])),
                 "confidence_min": float(min(r.confidence for r in test_routes)),
                 "errors": [{"instruction": x, "task": y, "routed": r.task, "cluster_task": r.cluster_task,
                             "confidence": round(r.confidence, 4)}
                            for x, y, r in zip(ttexts, tlabels, test_routes) if r.task != y]},
        "ood": {"n": len(ood), "rejected": float(np.mean([r.task == UNKNOWN for r in ood_routes])),
                "confidence_max": float(max(r.confidence for r in ood_routes)),
                "cluster_similarity_max": float(max(r.cluster_similarity for r in ood_routes)),
                "accepted": [{"instruction": x, "routed": r.task, "confidence": round(r.confidence, 4)}
                             for x, r in zip(ood, ood_routes) if r.task != UNKNOWN]},
        "threshold": router.threshold,
        "gate_calibration": info.get("gate_calibration", {}),
        "times": {"encode_train_seconds": round(enc_s, 3),
                  "encode_ms_per_sentence": round(1000 * enc_s / len(texts), 3),
                  "kmeans_fit_seconds": info.get("kmeans_fit_seconds"),
                  "router_build_seconds": info.get("build_seconds"),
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


def _pct(c: dict) -> str:
    return f"{100 * c['accuracy']:.1f} [{100 * c['ci95'][0]:.0f}, {100 * c['ci95'][1]:.0f}]"


def _typo_sections(rows: list[dict], meta: dict) -> list[str]:
    from lang.typos import KINDS

    L = ["", "## Mistyped instructions", "",
         "The held-out phrasings of test.json and dev_independent.json with 1, 2 and 3 typing errors of each kind "
         f"(`lang.typos`, seed {TYPO_SEED}: swapped, dropped or doubled letters, a QWERTY neighbour, two words "
         "joined, capitals and punctuation; the sets were fixed, and their fingerprint pinned by a test, before "
         "any router scored them). Accuracy in % with the gate on (an `unknown` counts as wrong), 95 % Wilson "
         "intervals. The spelling repair and the gate's calibration were chosen by cross-validation on train alone "
         "([lang/typo_selection.md](lang/typo_selection.md)).", ""]
    for r in rows:
        m = r.get("mistyped")
        if not m:
            continue
        L += [f"**{r['name']}**", "", "| kind | " + " | ".join(
            f"{name}: {n} error{'s' if n > 1 else ''}" for name in m for n in ERRORS) + " |",
              "|---" * (1 + len(m) * len(ERRORS)) + "|"]
        for kind in KINDS:
            L.append(f"| {kind} | " + " | ".join(_pct(m[name]["cells"][f"{kind}:{n}"]) for name in m for n in ERRORS)
                     + " |")
        L.append("| **all kinds** | " + " | ".join(_pct(m[name]["per_errors"][str(n)]) for name in m for n in ERRORS)
                 + " |")
        rej = {name: sum(c["rejected"] for c in m[name]["cells"].values()) for name in m}
        tot = {name: sum(c["n"] for c in m[name]["cells"].values()) for name in m}
        L += ["", "Rejected as unknown (false rejects) over all mistyped sets: "
              + "; ".join(f"{name} {rej[name]} / {tot[name]} ({100 * rej[name] / tot[name]:.1f} %)" for name in m), ""]
    L += ["## The fresh held-out set", "",
          f"test_fresh.json ({meta.get('n_fresh', 0)} phrasings, 4-5 per task) was written for this report by a "
          "helper session that saw only the task list with one-line descriptions, about half typed with errors "
          "as they came out (its own count per phrasing). It was committed before any router scored it and is used "
          "for no choice. Accuracy with 95 % Wilson intervals.", "",
          "| encoder | all | clean as typed | with typos | rejected |", "|---|---|---|---|---|"]
    for r in rows:
        f = r.get("fresh")
        if f:
            L.append(f"| {r['name']} | {f['all']['correct']} / {f['all']['n']}: {_pct(f['all'])} | "
                     f"{f['clean']['correct']} / {f['clean']['n']}: {_pct(f['clean'])} | "
                     f"{f['with typos']['correct']} / {f['with typos']['n']}: {_pct(f['with typos'])} | "
                     f"{f['all']['rejected']} |")
    for r in rows:
        f = r.get("fresh")
        if f and f["errors"]:
            def say(e: dict) -> str:
                fixed = f" (repaired: \"{e['repaired']}\")" if e["repaired"] not in (None, e["instruction"]) else ""
                return f"\"{e['instruction']}\"{fixed} ({e['task']}) -> {e['routed']}"

            L += ["", f"Misrouted, {r['name']}: " + "; ".join(say(e) for e in f["errors"][:12])
                  + (f"; ... {len(f['errors']) - 12} more in clustering.json" if len(f["errors"]) > 12 else "")]
    L += ["", "## Routing time", "",
          "Milliseconds per instruction routed one at a time (`router.route`), every 4th in-domain held-out "
          "phrasing x 3, in the report's process (the router's encoders on one thread, its runtime; the repair, "
          "the encoding (one pass when the gate scores in the routing encoder's space) and the gate). "
          "The machine is shared, so these are this run's figures, not a benchmark.", "",
          "| encoder | p50 ms | p95 ms | spelling repair p50 ms | goal (at most 5 ms) |", "|---|---|---|---|---|"]
    for r in rows:
        tm = r.get("routing_time")
        if tm:
            L.append(f"| {r['name']} | {tm['p50_ms']:.2f} | {tm['p95_ms']:.2f} | {tm['repair_p50_ms']:.3f} | "
                     f"{'met' if tm['p50_ms'] <= 5 else 'not met'} |")
    return L


def write_markdown(rows: list[dict], command: str, out: Path, meta: dict) -> None:
    L = ["# Instruction clustering and routing", "", f"Command: `{command}`  ", f"Machine: {meta['machine']}, "
         f"torch threads 1. Train {meta['n_train']} phrasings, test {meta['n_test']} (held out: never fitted or tuned "
         f"on), {meta['n_ood']} out-of-domain probes (reporting only), {meta['n_tasks']} tasks, K-Means "
         f"k = {meta['n_tasks']}.", "",
         "Silhouette / ARI / NMI, train: K-Means on the train embeddings against the task labels (silhouette "
         "Euclidean, scikit-learn's default). The fine-tuned encoder was trained on exactly these phrasings, so its "
         "train figures measure fit, not generalisation. Test: the held-out test phrasings, each assigned to its "
         "nearest K-Means centroid (fitted on train), against their task labels. Routing accuracy: an `unknown` counts "
         "as wrong; 'no gate' ignores the unknown gate. OOD rejected: share of the probe sentences answered "
         "`unknown`.", "",
         "| encoder | train silhouette | train ARI | train NMI | test silhouette | test ARI | test NMI | "
         "train routing acc | test routing acc | test acc, no gate | test rejected | OOD rejected |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        t = r["test"]
        L.append(f"| {r['name']} | {_f(r['train']['silhouette'])} | {_f(r['train']['ari'])} | "
                 f"{_f(r['train']['nmi'])} | "
                 f"{_f(t.get('silhouette'))} | {_f(t.get('ari'))} | {_f(t.get('nmi'))} | "
                 f"{_f(r['train']['routing_accuracy'])} | {_f(t['routing_accuracy'])} | "
                 f"{_f(t['routing_accuracy_no_gate'])} | {_f(t['rejected'])} | "
                 f"{_f(r['ood']['rejected'])} |")
    L.append(f"| paper (GTE-base, fine-tuned; train) | {PAPER['silhouette']} | {PAPER['ari']} | {PAPER['nmi']} "
             "| | | | | 1.0 | | | |")
    L += ["", "## Both earlier test sets", "",
          f"test.json ({meta['n_test']} phrasings, written with the train set, disjoint from it; held out) and "
          f"dev_independent.json ({meta.get('n_dev', 0)} phrasings, written by someone who saw only the task list and "
          "task descriptions, never train.json). dev_independent.json was called test_independent.json and reported "
          "as held out; it is a **development set** now: its misses chose new train phrasings, 20 of its sentences "
          "were dropped from train, and the gate's rule was changed after its rates had been seen, so its figures "
          "are not held-out figures. Accuracy with 95 % Wilson intervals; an `unknown` counts as wrong; rotations "
          "and lifts: routed to the right direction / location.", "",
          "| encoder | test set | n | accuracy | accuracy, no gate | rotations | lifts | rejected |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        for name, t in r.get("test_sets", {}).items():
            lo, hi = t["ci95"]
            glo, ghi = t["ci95_no_gate"]
            L.append(f"| {r['name']} | {name} | {t['n']} | "
                     f"{100 * t['accuracy']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] | "
                     f"{100 * t['accuracy_no_gate']:.1f} % [{100 * glo:.1f}, {100 * ghi:.1f}] | "
                     f"{t['rotations'][0]} / {t['rotations'][1]} | {t['lifts'][0]} / {t['lifts'][1]} | "
                     f"{t['rejected']} |")
    for r in rows:
        for name, t in r.get("test_sets", {}).items():
            if t["confusions"]:
                L += ["", f"Confusion pairs, {r['name']}, {name} (true task -> routed, count): "
                      + "; ".join(f"{c['task']} -> {c['routed']} x{c['n']}" for c in t["confusions"][:15])
                      + (f"; ... {len(t['confusions']) - 15} more pairs in clustering.json"
                         if len(t["confusions"]) > 15 else "")]
    L += _typo_sections(rows, meta)
    L += ["", "## The gate on held-out sentences", "",
          "False rejects: in-domain phrasings (test.json, dev_independent.json and test_fresh.json, as typed) "
          "answered `unknown`; the mistyped sets' rejections are in the mistyped table above. False accepts: held-out "
          "out-of-domain sentences (the ood.json probes and ood_heldout.json, "
          f"{meta.get('n_ood_heldout', 0)} written apart "
          f"from the {meta.get('n_ood_train', 0)} calibration sentences) not answered `unknown`. "
          "95 % Wilson intervals.", "",
          "| encoder | threshold | false rejects | false accepts | in-domain conf min | OOD conf max | "
          "false accepts per kind |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        g = r.get("gate")
        if not g:
            continue
        fr, fa = g["false_reject"], g["false_accept"]
        kinds = ", ".join(f"{k} {v['accepted']}/{v['n']}" for k, v in fa["per_kind"].items())
        L.append(f"| {r['name']} | {g['threshold']:.4f} | {fr['rejected']} / {fr['n']} ({100 * fr['rate']:.1f} % "
                 f"[{100 * fr['ci95'][0]:.1f}, {100 * fr['ci95'][1]:.1f}]) | {fa['accepted']} / {fa['n']} "
                 f"({100 * fa['rate']:.1f} % [{100 * fa['ci95'][0]:.1f}, {100 * fa['ci95'][1]:.1f}]) | "
                 f"{g['in_domain_conf_min']:.3f} | {g['ood_conf_max']:.3f} | {kinds} |")
    for r in rows:
        g = r.get("gate")
        if g and g["false_accept"]["accepted"]:
            L += ["", f"Accepted out-of-domain sentences, {r['name']}: " + "; ".join(
                f"\"{e['instruction']}\" ({e['kind']}) -> {e['routed']} ({e['confidence']:.3f})"
                for e in g["false_accept"]["sentences"][:12])
                + (f"; ... {len(g['false_accept']['sentences']) - 12} more in clustering.json"
                   if len(g["false_accept"]["sentences"]) > 12 else "")]
    L += ["", "## The unknown gate, and times", "",
          "Gate score: cosine of the instruction's embedding to the nearest train phrasing's, in the gate's space "
          "(`RouterSettings.gate_space`; default `routing`: the encoder that routes, fine-tuned or raw, so one "
          "encoder pass per instruction). Threshold: "
          f"calibrated on train-side data only (leave-fold-out train phrasings and the {meta.get('n_ood_train', 0)} "
          "sentences of ood_train.json) by the rule "
          f"`{rows[0]['gate_calibration'].get('rule', 'min_errors') if rows else ''}` "
          "(ood_rate: accept the set share (15 %) of ood_train, chosen by cross-validation on train, "
          "[lang/typo_selection.md](lang/typo_selection.md) stage 2; no_false_reject: just below the lowest "
          "in-domain score; min_errors: the fewest rejections + acceptances); see lang/gate.py.", "",
          "| encoder | threshold | calib. in-domain min | calib. OOD-train max | test conf min | probe OOD conf max | "
          "probe OOD max centroid cos | fine-tune s | router build s | K-Means fit s | encode ms / sentence |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c, t = r["gate_calibration"], r["times"]
        ft = "n/a" if t["finetune_seconds"] is None else f"{t['finetune_seconds']:.1f}"
        L.append(f"| {r['name']} | {r['threshold']:.4f} | {_f(c.get('in_domain_min'))} | {_f(c.get('ood_max'))} | "
                 f"{r['test']['confidence_min']:.3f} | {r['ood']['confidence_max']:.3f} | "
                 f"{r['ood']['cluster_similarity_max']:.3f} | {ft} | {t['router_build_seconds']} | "
                 f"{t['kmeans_fit_seconds']} | {t['encode_ms_per_sentence']} |")
    for r in rows:
        if r["finetune"]:
            L += ["", f"Fine-tuning of {r['name']}: `{json.dumps(r['finetune'])}`, chosen by cross-validation on "
                  "the train phrasings only (finetune_selection.md)."]
            break
    L += ["", "## Misrouted test phrasings and accepted OOD probes", ""]
    for r in rows:
        L.append(f"**{r['name']}**: {len(r['test']['errors'])} of {r['test']['n']} test phrasings misrouted, "
                 f"{len(r['ood']['accepted'])} of {r['ood']['n']} OOD probes accepted.")
        L.append("")
        errs = r["test"]["errors"]
        for e in errs[:25]:
            L.append(f"- \"{e['instruction']}\" ({e['task']}) -> {e['routed']} (gate {e['confidence']:.3f})")
        if len(errs) > 25:
            L.append(f"- ... {len(errs) - 25} more in clustering.json")
        for e in r["ood"]["accepted"][:20]:
            L.append(f"- OOD \"{e['instruction']}\" -> {e['routed']} (gate {e['confidence']:.3f})")
        L.append("")
    L += ["## Plots", "", "PCA of the routing-space embeddings (axes fitted on train); train and test phrasings "
          "coloured by task:", ""]
    for r in rows:
        L.append(f"- {r['name']}: [{r['plot']}]({r['plot']})")
    (out / "clustering.md").write_text("\n".join(L) + "\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lang.tools.report", description=__doc__.split("\n\n")[0])
    p.add_argument("--encoder", action="append", default=None,
                   help="encoder name or local folder; repeat for several (default: minilm)")
    p.add_argument("--variants", default=",".join(VARIANTS),
                   help=f"comma list of {', '.join(VARIANTS)} (default all; plain: fine-tuned, no spelling repair)")
    p.add_argument("--train", default=str(TRAIN_PATH))
    p.add_argument("--test", default=str(TEST_PATH))
    p.add_argument("--ood", default=str(OOD_PATH), help="out-of-domain probes (reporting only)")
    p.add_argument("--ood-train", default=str(OOD_TRAIN_PATH),
                   help="out-of-domain sentences that calibrate the gate: a file, or several joined by commas")
    p.add_argument("--dev", "--test-independent", dest="dev", default=str(DEV_PATH),
                   help="the development set (dev_independent.json: written apart from train, but its misses "
                        "have guided choices; reported as development, not held out)")
    p.add_argument("--fresh", default=str(TEST_FRESH_PATH),
                   help="the fresh held-out set (test_fresh.json: typos as typed; used for no choice)")
    p.add_argument("--ood-heldout", default=str(OOD_HELDOUT_PATH),
                   help="held-out out-of-domain sentences for the gate's false-accept rate (reporting only)")
    p.add_argument("--out", default="results")
    p.add_argument("--cache-dir", default=None)
    p.add_argument("--rebuild", action="store_true", help="refit routers even if cached (times then are this run's)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    command = " ".join(["python -m lang.tools.report",
                        *(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))])
    variants = [v.strip() for v in a.variants.split(",") if v.strip()]
    bad = sorted(set(variants) - set(VARIANTS))
    if bad:
        p.error(f"unknown variants {bad}; choose from: {', '.join(VARIANTS)}")
    train = load_instructions(a.train, min_per_task=2)
    test = load_instructions(a.test, min_per_task=1, tasks=list(train))
    check_disjoint(train, test)
    test2 = {t: v for t, v in load_instructions(a.dev, min_per_task=1).items() if t in train}
    check_disjoint(train, test2)
    fresh, fresh_typos = load_fresh(a.fresh)
    fresh = {t: v for t, v in fresh.items() if t in train}
    check_disjoint(train, fresh)
    ood = load_ood(a.ood)
    held_ood, held_kinds = load_ood_kinds(a.ood_heldout)
    ood_train = [x for path in a.ood_train.split(",") if path.strip() for x in load_ood(path.strip())]
    cal = {normalize(x) for x in ood_train}
    overlap = ({normalize(x) for x in ood} | {normalize(x) for x in held_ood}) & cal
    if overlap:
        p.error(f"the held-out OOD sentences and the gate's OOD train sentences overlap: {sorted(overlap)[:5]}")
    gate_ood, gate_kinds = [*ood, *held_ood], [*(["probe (ood.json)"] * len(ood)), *held_kinds]
    in_domain = [*flatten(test)[0], *flatten(test2)[0], *flatten(fresh)[0]]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for enc in a.encoder or [DEFAULT_ENCODER]:
        for v in variants:
            settings = RouterSettings(seed=a.seed) if v != "plain" else RouterSettings(seed=a.seed, spelling=None)
            router = get_router(enc, v != "raw", instructions=train, ood_train=ood_train,
                                settings=settings, cache_dir=a.cache_dir, rebuild=a.rebuild)
            row, emb = evaluate(router, train, test, ood)
            row["variant"] = v
            row["spelling"] = None if settings.spelling is None else settings.spelling.as_dict()
            row["gate_calibration_scores"] = settings.gate_calibration
            row["test_sets"] = held_out_set(router, {"test.json": test, "dev_independent.json": test2})
            row["fresh"] = fresh_set(router, fresh, fresh_typos)
            row["mistyped"] = mistyped_sets(router, {"test.json": test, "dev_independent.json": test2})
            row["gate"] = gate_rates(router, in_domain, gate_ood, gate_kinds)
            row["routing_time"] = routing_time(router, in_domain[::4])
            short = Path(enc).name if enc != DEFAULT_ENCODER else enc
            row["name"] = f"{short} {VARIANTS[v]}"
            row["plot"] = f"pca_{short}_{v}.png"
            plot_pca(emb, list(train), f"{row['name']}: PCA of train and test embeddings", out / row["plot"])
            rows.append(row)
            print(f"{row['name']}: ARI {row['train']['ari']:.3f} NMI {row['train']['nmi']:.3f} silhouette "
                  f"{row['train']['silhouette']:.3f} test acc {row['test']['routing_accuracy']:.3f} "
                  f"OOD rejected {row['ood']['rejected']:.2f}", file=sys.stderr)
    meta = {"machine": platform.platform(), "n_train": sum(map(len, train.values())),
            "n_test": sum(map(len, test.values())), "n_ood": len(ood), "n_tasks": len(train),
            "n_dev": sum(map(len, test2.values())), "n_fresh": sum(map(len, fresh.values())),
            "n_ood_heldout": len(held_ood),
            "n_ood_train": len(cal)}
    (out / "clustering.json").write_text(json.dumps({"command": command, **meta, "paper": PAPER, "rows": rows},
                                                    indent=2) + "\n")
    write_markdown(rows, command, out, meta)
    print(f"wrote {out / 'clustering.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
