"""python -m lang.tools.typo_select: choose the spelling repair and the gate's calibration by
cross-validation on the train phrasings alone.

    python -m lang.tools.typo_select                 # writes results/lang/typo_selection.{md,json}

The train phrasings are dealt into 3 folds per task (``lang.crossval.split_folds``, seed 0); the
``ood_train.json`` calibration sentences into 3 folds too. Per fold the encoder is fine-tuned on
the other two folds (the shipped recipe, cached under ``<cache>/lang/cv/``), K-Means is fitted
on them, the gate's references are their base-encoder embeddings, and the speller's vocabulary is
their words. The held-out fold is routed clean and with 1, 2 and 3 errors of each of
``lang.typos.KINDS`` (seed 1000 + fold: never seed 0, which defines the held-out test sets); the
held-out OOD fold gives the false-accept rate of a gate calibrated on the other OOD folds.

Candidates: no repair (today's router), then spellers (``lang.spelling.SpellerSettings``), each
with the gate calibrated as today (``clean``: leave-fold-out scores of the clean calibration
phrasings, rule ``no_false_reject``) or on repaired mistyped phrasings too (``typed``: the same
phrasings with 1 and 2 errors of every kind, seed 2000 + fold, repaired, scored against the
other sub-folds).

Stage 2 (added on 2026-12-25, after stage 1's router, gating with the base encoder, took two encoder
passes, about 11 ms, against the issue's 5 ms goal): every candidate speller again, with the gate in
the fold's fine-tuned encoder's space, so that routing takes one pass. Its in-domain calibration
scores come from phrasings that encoder was trained on, so its threshold is set from the OOD side
alone: the (1 - q) quantile of the other OOD folds' scores, q = 0.10, 0.15 or 0.20 (lang.gate rule
``ood_rate``). Its rule, fixed before these rows were added to the run: among the stage-2 rows with a
false-accept rate of at most 20 % and clean accuracy of at least 99 % (the issue's goals), the highest
mean mistyped accuracy, earlier within 0.2 points. A quick look at the chosen speller with these three
q (the same folds) came before the rule. No held-out set is read here either.

The last candidate (``context_vocab``: a vocabulary word the train phrasings never put after the
word before it, repaired to one they do that it could be a dropped or swapped letter of) was added
after stage 2 had chosen, from the misses of the development set (dev_independent.json, mistyped
at seed 0), where "off" typed as "of" was the commonest; the rules did not change. It raised stage
2's best mean (0.9805 against 0.9800) and with it the tie window, so stage 2's choice moved from
"edits 1/1/2, context" (now 0.0003 outside the window) to the earlier "corrects English words,
context"; the new candidate itself came later in the list and lost the tie.

The two ``context`` candidates were added after the first run had chosen "corrects English
words" (whose worst kind at two errors, dropped letters, stayed under the issue's 95 %); the rule
did not change, and no held-out set had been scored. The rule, fixed before the first run: among
the candidates whose pooled false-accept rate is at most today's router's plus 2 points, the
highest mean accuracy over the 18 mistyped sets (gate on, an ``unknown`` counts as wrong); a
candidate within 0.2 points of the best that comes earlier in the list (the list runs from the
simplest) wins.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import random
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path("results/lang/typo_selection.md")
ERRORS = (1, 2, 3)
FA_SLACK = 0.02
TIE = 0.002


def candidates():
    from lang.spelling import SpellerSettings

    def S(**kw):  # noqa: N802 - the candidates' settings, every field explicit
        return SpellerSettings(**{"context": False, **kw})

    return [("none", None),
            ("edits 1/1/2", S()),
            ("edits 1/1/2, no first-letter tie-break", S(first_letter=False)),
            ("edits 1/2/2", S(max_edits=(1, 2, 2))),
            ("edits 0/1/2", S(max_edits=(0, 1, 2))),
            ("edits 1/1/1", S(max_edits=(1, 1, 1))),
            ("edits 1/1/2, no split", S(split_joined=False)),
            ("edits 1/1/2, corrects English words", S(keep_english=False)),
            # added after the first run (its table is this one's first 16 rows): train word pairs as context
            ("edits 1/1/2, context", S(context=True)),
            ("edits 1/1/2, corrects English words, context", S(keep_english=False, context=True)),
            # added after stage 2 had chosen (rules unchanged): a dropped letter that makes another vocabulary
            # word ("turn of the light"), the commonest miss of the development set dev_independent.json
            ("edits 1/1/2, context, in-vocabulary context", S(context=True, context_vocab=True))]


GATES = ("clean", "typed")  # stage 1: the gate in the base encoder's space, rule no_false_reject
#: stage 2: the gate in the fold's fine-tuned encoder's space (one encoder pass per instruction), its
#: threshold accepting this share of the other OOD folds (lang.gate rule "ood_rate")
ROUTING_GATES = {"routing q=0.10": 0.10, "routing q=0.15": 0.15, "routing q=0.20": 0.20}
STAGE2_FA, STAGE2_CLEAN = 0.20, 0.99  # the goals, as the stage-2 rule's bounds


def _ood_folds(n: int, k: int, seed: int = 0) -> np.ndarray:
    order = list(range(n))
    random.Random(seed).shuffle(order)
    f = np.empty(n, dtype=np.int64)
    for rank, i in enumerate(order):
        f[i] = rank % k
    return f


class _Embed:
    """Embeddings memoised by text (many candidates repair a sentence the same way)."""

    def __init__(self, encoder):
        self.encoder, self.memo = encoder, {}

    def __call__(self, texts: list[str]) -> np.ndarray:
        todo = list(dict.fromkeys(t for t in texts if t not in self.memo))
        if todo:
            for t, e in zip(todo, self.encoder.encode(todo)):
                self.memo[t] = e
        return np.stack([self.memo[t] for t in texts]) if texts else np.zeros((0, 384), np.float32)


def _fold_encoder(rest, fold: int, cache: Path, log, runtime: str):
    from lang.encoders import load_encoder
    from lang.finetune import FinetuneConfig, finetune
    from lang.instructions import fingerprint

    key = hashlib.sha256(json.dumps({"rest": fingerprint(rest), "ft": FinetuneConfig().asdict()},
                                    sort_keys=True).encode()).hexdigest()[:16]
    folder = cache / "lang" / "cv" / f"fold{fold}-{key}"
    if not (folder / "finetune_info.json").is_file():
        log(f"fold {fold + 1}: fine-tuning on {sum(map(len, rest.values()))} phrasings (cached in {folder})")
        tmp = folder.with_name(folder.name + ".partial")
        finetune(rest, tmp, config=FinetuneConfig())
        tmp.rename(folder)
    return load_encoder(folder, runtime=runtime)


def run(log=print, cache: Path | None = None, runtime: str | None = None) -> dict:
    from lang.build import default_cache_dir
    from lang.crossval import split_folds
    from lang.encoders import DEFAULT_ENCODER, load_encoder
    from lang.gate import calibrate_threshold, fold_ids, leave_fold_out_scores, nearest_similarity
    from lang.instructions import OOD_TRAIN_PATH, flatten, load_ood, load_train
    from lang.router import InstructionRouter
    from lang.spelling import Speller, english_words
    from lang.typos import KINDS, corrupt

    from lang.build import RouterSettings

    cache = cache or default_cache_dir()
    runtime = runtime or RouterSettings().runtime  # the shipped router's: it is fitted and routes with it
    train, ood = load_train(), load_ood(OOD_TRAIN_PATH)
    ood_fold = _ood_folds(len(ood), 3)
    base = load_encoder(DEFAULT_ENCODER, runtime=runtime)
    base_embed = _Embed(base)
    english = english_words()
    cands = candidates()
    sets = [("clean", 0)] + [(k, n) for k in KINDS for n in ERRORS]
    # tallies[(cand, gate)][set] = [correct, total]; fa[(cand, gate)] = [accepted, total]; fr similarly
    tallies: dict = {}
    fa: dict = {}
    fr: dict = {}
    thresholds: dict = {}
    t_start = time.perf_counter()
    for f, (rest, held) in enumerate(split_folds(train, 3, 0)):
        enc = _fold_encoder(rest, f, cache, log, runtime)
        embed = _Embed(enc)
        texts, labels = flatten(rest)
        htexts, hlabels = flatten(held)
        router = InstructionRouter.fit(embed(texts), labels, tasks=list(train), seed=0, n_init=10)
        refs = base_embed(texts)
        sub = fold_ids(rest, 3, 0)
        clean_in = leave_fold_out_scores(refs, sub)  # the gate's calibration scores on the rest, as lang.build's
        cal_ood = [s for s, g in zip(ood, ood_fold) if g != f]
        test_ood = [s for s, g in zip(ood, ood_fold) if g == f]
        typed_cal = [(corrupt(t, k, n, seed=2000 + f), i) for i, t in enumerate(texts) for k in KINDS for n in (1, 2)]
        held_sets = {(k, n): [corrupt(t, k, n, seed=1000 + f) if n else t for t in htexts] for k, n in sets}
        for name, settings in cands:
            speller = None if settings is None else Speller.from_instructions(rest, settings, english)
            fix = (lambda xs: list(xs)) if speller is None else (lambda xs: [speller.correct(x) for x in xs])

            def tally(key, th, gate_embed, gate_refs):
                """Count the held-out fold's sets and OOD sentences for one gate (its space and threshold)."""
                thresholds.setdefault(key, []).append(th)
                tl = tallies.setdefault(key, {s: [0, 0] for s in sets})
                rej = fr.setdefault(key, [0, 0])
                for s in sets:
                    fixed = fix(held_sets[s])
                    pred, _ = router.assign(embed(fixed))
                    ok_gate = nearest_similarity(gate_embed(fixed), gate_refs) >= th
                    tl[s][0] += int(sum(p == y and g for p, y, g in zip(pred, hlabels, ok_gate)))
                    tl[s][1] += len(hlabels)
                    rej[0] += int((~ok_gate).sum())
                    rej[1] += len(hlabels)
                acc = fa.setdefault(key, [0, 0])
                acc[0] += int((nearest_similarity(gate_embed(fix(test_ood)), gate_refs) >= th).sum())
                acc[1] += len(test_ood)

            ood_cal = nearest_similarity(base_embed(fix(cal_ood)), refs)
            tt = [t for t, _ in typed_cal]
            typed_emb = base_embed(fix(tt))
            idx = np.array([i for _, i in typed_cal])
            tsims = typed_emb @ refs.T
            tsims[sub[idx][:, None] == sub[None, :]] = -np.inf
            typed_in = np.concatenate([clean_in, tsims.max(axis=1)])
            for gate in GATES:
                in_scores = clean_in if gate == "clean" else typed_in
                th = calibrate_threshold(in_scores, ood_cal, "no_false_reject")["threshold"]
                tally((name, gate), th, base_embed, refs)
            ft_refs = embed(texts)
            ft_ood_cal = nearest_similarity(embed(fix(cal_ood)), ft_refs)
            for gate, rate in ROUTING_GATES.items():
                th = calibrate_threshold(ft_ood_cal, ft_ood_cal, "ood_rate", ood_rate=rate)["threshold"]
                tally((name, gate), th, embed, ft_refs)
        log(f"fold {f + 1}/3 done ({time.perf_counter() - t_start:.0f} s)")
    rows = []
    for name, settings in cands:
        for gate in (*GATES, *ROUTING_GATES):
            key = (name, gate)
            per = {f"{k}:{n}": tallies[key][(k, n)][0] / tallies[key][(k, n)][1] for k, n in sets}
            typed = [per[f"{k}:{n}"] for k, n in sets if n]
            rows.append({"candidate": name, "settings": None if settings is None else settings.as_dict(), "gate": gate,
                         "accuracy": per, "mistyped_mean": float(np.mean(typed)),
                         "at_two_min": min(per[f"{k}:2"] for k in KINDS),
                         "false_accept": fa[key][0] / fa[key][1], "n_ood": fa[key][1],
                         "false_reject": fr[key][0] / fr[key][1], "n_in_domain": fr[key][1],
                         "thresholds": [round(x, 4) for x in thresholds[key]]})
    today = next(r for r in rows if r["candidate"] == "none" and r["gate"] == "clean")
    ok = [r for r in rows if r["gate"] in GATES and r["false_accept"] <= today["false_accept"] + FA_SLACK]
    best = max(r["mistyped_mean"] for r in ok)
    chosen = next(r for r in ok if r["mistyped_mean"] >= best - TIE)
    ok2 = [r for r in rows if r["gate"] in ROUTING_GATES and r["false_accept"] <= STAGE2_FA
           and r["accuracy"]["clean:0"] >= STAGE2_CLEAN]
    chosen2 = None
    if ok2:
        best2 = max(r["mistyped_mean"] for r in ok2)
        chosen2 = next(r for r in ok2 if r["mistyped_mean"] >= best2 - TIE)
    return {"rows": rows, "chosen": {"candidate": chosen["candidate"], "gate": chosen["gate"],
                                     "settings": chosen["settings"]},
            "chosen_stage2": None if chosen2 is None else {"candidate": chosen2["candidate"], "gate": chosen2["gate"],
                                                           "settings": chosen2["settings"]},
            "rule": f"false accept <= today's + {FA_SLACK:.2f}; highest mean mistyped accuracy; earlier within {TIE}",
            "rule_stage2": (f"gate in the routing space (one encoder pass); false accept <= {STAGE2_FA:.2f} and clean "
                            f">= {STAGE2_CLEAN:.2f}; highest mean mistyped accuracy; earlier within {TIE}"),
            "seconds": round(time.perf_counter() - t_start, 1), "n_train": sum(map(len, train.values())),
            "runtime": runtime,
            "n_ood": len(ood)}


def _stage2(res: dict) -> str:
    c = res.get("chosen_stage2")
    return "none qualified" if c is None else f"{c['candidate']}, gate `{c['gate']}`"


def markdown(res: dict) -> str:
    from lang.typos import KINDS

    ch = res["chosen"]
    lines = ["# Spelling repair and gate calibration, chosen on train alone", "",
             "Command: `python -m lang.tools.typo_select` (raw numbers: [typo_selection.json](typo_selection.json)). "
             f"3-fold cross-validation over the {res['n_train']} train phrasings and the {res['n_ood']} ood_train "
             "sentences (see the module docstring); no test set is read. Held-out folds corrupted with "
             "lang.typos at seed 1000 + fold. Accuracy with the gate on (an `unknown` counts as wrong). Encoders "
             f"run with `{res.get('runtime', 'torch')}` (lang.encoders), as the shipped router does.", "",
             f"Stage 1 rule (fixed before the first run; base-space gates `clean` and `typed`): {res['rule']}.", "",
             f"**Stage 1 chose: {ch['candidate']}, gate `{ch['gate']}`.**", "",
             "Stage 2 (added after stage 1's router missed the 5 ms routing-time goal with two encoder passes; "
             "rule fixed before its candidates were added to this run): "
             f"{res.get('rule_stage2', 'not run')}.", "",
             f"**Stage 2 chose: {_stage2(res)}** (the shipped router: lang.build.RouterSettings).", "",
             "| candidate | gate | clean | " + " | ".join(f"{k} 1 / 2 / 3" for k in KINDS)
             + " | mean mistyped | worst kind at 2 | false reject | false accept (OOD folds) |",
             "|---" * (6 + len(KINDS)) + "|"]
    for r in res["rows"]:
        a = r["accuracy"]
        cells = [f"{100 * a[f'{k}:1']:.1f} / {100 * a[f'{k}:2']:.1f} / {100 * a[f'{k}:3']:.1f}" for k in KINDS]
        c2 = res.get("chosen_stage2") or {}
        mark = "**" if (r["candidate"], r["gate"]) in ((ch["candidate"], ch["gate"]),
                                                        (c2.get("candidate"), c2.get("gate"))) else ""
        lines.append(f"| {mark}{r['candidate']}{mark} | {r['gate']} | {100 * a['clean:0']:.1f} | " + " | ".join(cells)
                     + f" | {100 * r['mistyped_mean']:.1f} | {100 * r['at_two_min']:.1f} | "
                       f"{100 * r['false_reject']:.1f} % | {100 * r['false_accept']:.1f} % |")
    lines += ["", f"Ran in {res['seconds']:.0f} s (fine-tuned fold encoders cached; the first run fine-tunes three)."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lang.tools.typo_select", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--cache-dir", default=None)
    from lang.encoders import RUNTIMES

    ap.add_argument("--runtime", default=None, choices=RUNTIMES,
                    help="the encoders' runtime (default: the shipped router's, RouterSettings().runtime)")
    a = ap.parse_args(argv)
    import lang.encoders  # noqa: F401  (one torch thread, offline hub: set on import)
    from sim.cache import atomic_write_text

    res = run(log=lambda m: print(m, file=sys.stderr, flush=True),
              cache=Path(a.cache_dir).expanduser() if a.cache_dir else None, runtime=a.runtime)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out.with_suffix(".json"), json.dumps(res, indent=1) + "\n")
    atomic_write_text(out, markdown(res))
    print(f"wrote {out}: stage 1 chose {res['chosen']['candidate']}, gate {res['chosen']['gate']}; stage 2 chose "
          f"{_stage2(res)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
