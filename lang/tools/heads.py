"""python -m lang.tools.heads: router heads beside K-Means, by cross-validation on the train phrasings only.

    python -m lang.tools.heads [--folds 3] [--seed 0] [--out results/lang]

The fine-tuning setting is FinetuneConfig()'s (the one lang.tools.select chose). Each fold:
fine-tune on the other folds, embed both parts, and route the held-out fold with every head fitted
on the fold's train part:

- ``kmeans``: K-Means (k = number of tasks) and the Hungarian mapping, the paper's router;
- ``prototype``: the nearest class mean;
- ``knn1`` / ``knn5``: (similarity-weighted) votes of the nearest train phrasings;
- ``logreg``: scikit-learn's logistic regression on the fine-tuned embedding, and
  ``logreg_base+ft`` on it joined with the base encoder's.

Writes router_heads.md and .json: per head the held-out accuracy per fold and pooled, with a 95 %
Wilson interval, and the phrasings each head misroutes. The test sets are not read.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HEADS = ("kmeans", "prototype", "knn1", "knn5", "logreg", "logreg_base+ft")


def route_heads(E: np.ndarray, y: list[str], HE: np.ndarray, B: np.ndarray, HB: np.ndarray,
                tasks: list[str], seed: int = 0) -> dict[str, list[str]]:
    """Held-out predictions of every head, fitted on train embeddings ``E`` (fine-tuned) / ``B`` (base)."""
    from sklearn.linear_model import LogisticRegression

    from lang.router import InstructionRouter

    idx = {t: i for i, t in enumerate(tasks)}
    yi = np.array([idx[t] for t in y])
    names = np.array(tasks)
    out: dict[str, list[str]] = {}
    out["kmeans"] = InstructionRouter.fit(E, list(y), tasks=tasks, seed=seed).assign(HE)[0]
    proto = np.stack([E[yi == i].mean(0) for i in range(len(tasks))])
    proto /= np.linalg.norm(proto, axis=1, keepdims=True)
    out["prototype"] = list(names[np.argmax(HE @ proto.T, axis=1)])
    sims = HE @ E.T
    for k in (1, 5):
        nn = np.argsort(-sims, axis=1)[:, :k]
        votes = np.zeros((len(HE), len(tasks)))
        rows = np.arange(len(HE))
        for j in range(k):
            np.add.at(votes, (rows, yi[nn[:, j]]), sims[rows, nn[:, j]])
        out[f"knn{k}"] = list(names[votes.argmax(1)])
    lr = LogisticRegression(C=10.0, max_iter=3000, random_state=seed).fit(E, yi)
    out["logreg"] = list(names[lr.predict(HE)])
    lr2 = LogisticRegression(C=10.0, max_iter=3000, random_state=seed).fit(np.hstack([E, B]), yi)
    out["logreg_base+ft"] = list(names[lr2.predict(np.hstack([HE, HB]))])
    return out


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog="python -m lang.tools.heads", description=__doc__.split("\n\n")[0])
    ap.add_argument("--encoder", default="minilm")
    ap.add_argument("--instructions", help="train instruction file (default: lang/data/train.json)")
    ap.add_argument("--folds", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/lang", help="folder for router_heads.md / .json")
    a = ap.parse_args(argv)
    if a.folds < 2:
        ap.error(f"--folds must be >= 2, got {a.folds}")
    from lang.crossval import split_folds
    from lang.encoders import load_encoder, set_offline
    from lang.finetune import FinetuneConfig, finetune
    from lang.instructions import TRAIN_PATH, fingerprint, flatten, load_train
    from lang.tools.report import wilson

    set_offline()
    import torch

    torch.set_num_threads(1)
    train = load_train(a.instructions or TRAIN_PATH)
    base = load_encoder(a.encoder)
    cfg = FinetuneConfig()
    tasks = list(train)
    correct = {h: [] for h in HEADS}
    per_fold = {h: [] for h in HEADS}
    errors = {h: [] for h in HEADS}
    t0 = time.perf_counter()
    for f, (rest, held) in enumerate(split_folds(train, a.folds, a.seed)):
        with tempfile.TemporaryDirectory(prefix="lang-heads-") as tmp:
            finetune(rest, tmp, encoder=base, config=cfg)
            ft = load_encoder(tmp)
            X, y = flatten(rest)
            H, hy = flatten(held)
            E, HE = ft.encode(X), ft.encode(H)
        B, HB = base.encode(X), base.encode(H)
        preds = route_heads(E, y, HE, B, HB, tasks, a.seed)
        for h in HEADS:
            ok = [p == t for p, t in zip(preds[h], hy)]
            correct[h] += ok
            per_fold[h].append(float(np.mean(ok)))
            errors[h] += [{"fold": f, "instruction": x, "task": t, "routed": p}
                          for x, t, p in zip(H, hy, preds[h]) if p != t]
        print(f"fold {f + 1}/{a.folds}: " + ", ".join(f"{h} {per_fold[h][-1]:.3f}" for h in HEADS), file=sys.stderr)
    rows = [{"head": h, "per_fold": per_fold[h], "accuracy": float(np.mean(correct[h])), "n": len(correct[h]),
             "ci95": list(wilson(int(sum(correct[h])), len(correct[h]))), "errors": errors[h]} for h in HEADS]
    cmd = ("python -m lang.tools.heads " + shlex.join(argv)).strip()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    payload = {"command": cmd, "encoder": base.identity, "finetune": cfg.asdict(),
               "instructions_sha256": fingerprint(train), "n_folds": a.folds, "seed": a.seed,
               "seconds": round(time.perf_counter() - t0, 1), "rows": rows}
    from sim.cache import atomic_write_text

    atomic_write_text(out / "router_heads.json", json.dumps(payload, indent=1) + "\n")
    L = ["# Router heads beside K-Means, by cross-validation on the train phrasings", "",
         f"Command: `{cmd}`  ",
         f"Encoder `{base.identity}` fine-tuned with `{json.dumps(cfg.asdict())}` on each fold's "
         f"train part; {len(train)} tasks, {sum(map(len, train.values()))} phrasings, {a.folds}-fold CV per task, "
         f"seed {a.seed}. The test sets are not read.", "",
         "| head | held-out accuracy (95 % CI) | per fold | misrouted |", "|---|---|---|---|"]
    for r in rows:
        lo, hi = r["ci95"]
        L.append(f"| {r['head']} | {100 * r['accuracy']:.2f} % [{100 * lo:.1f}, {100 * hi:.1f}] | "
                 + " / ".join(f"{v:.3f}" for v in r["per_fold"]) + f" | {len(r['errors'])} |")
    km = {(e["fold"], e["instruction"]) for e in rows[0]["errors"]}
    L += ["", "Misrouted by K-Means (the others' misses are in router_heads.json; shared with K-Means: "
          + ", ".join(f"{r['head']} {len(km & {(e['fold'], e['instruction']) for e in r['errors']})} "
                      f"of {len(r['errors'])}"
                      for r in rows[1:]) + "):", ""]
    L += [f"- \"{e['instruction']}\" ({e['task']}) -> {e['routed']}" for e in rows[0]["errors"]]
    atomic_write_text(out / "router_heads.md", "\n".join(L) + "\n")
    print(f"wrote {out / 'router_heads.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
