"""The search settings side by side on the A-C validation folds, each paired with a base setting.

An experiment report (``kind = "search_ac"``, results/experiments/search_ac.toml): its runs are the
search policy under several search specs (presets, mechanisms), each live in one of A, B, C and
searching the other two, on the tasks, neutral and chains protocols. Per setting the folds are
pooled (an episode is (scene, protocol, id), so every setting runs the same episodes) and compared
with the base (``base``, default ``ours``) on the shared episodes: McNemar's exact test on tasks and
neutral together (Holm over the settings that are not references), and the mean chain length's
difference with a paired BCa interval. Scene D is never read: a run in D is refused.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

SUCCESS = ("tasks", "neutral")


def _pct(k: int, n: int) -> str:
    from policy.stats import wilson

    if not n:
        return "-"
    lo, hi = wilson(k, n)
    return f"{100 * k / n:.1f} [{100 * lo:.0f}, {100 * hi:.0f}]"


def collect(runs: list[tuple[str, Path]], labels: dict[str, str] | None = None) -> dict[str, dict]:
    """label -> {"outcomes": {key: success}, "lengths": {key: completed}, "n": {protocol: episodes},
    "planned": {protocol: episodes}, "searches": [...], "timeouts": int, "episodes": int, "spec": str}."""
    from policy.protocols import get_protocol
    from policy.run_folder import load_run

    out: dict[str, dict] = {}
    for name, folder in runs:
        cfg, rows = load_run(folder)
        if cfg.get("scene") == "D":
            raise ValueError(f"{folder}: a run in scene D; the A-C comparison reads the training scenes only")
        label = (labels or {}).get(name) or cfg["search"]
        s = out.setdefault(label, {"outcomes": {}, "lengths": {}, "n": defaultdict(int), "planned": defaultdict(int),
                                   "searches": [], "timeouts": 0, "episodes": 0, "spec": cfg["search"]})
        protocol, scene = cfg["protocol"], cfg["scene"]
        s["planned"][protocol] += get_protocol(protocol).planned(int(cfg["episodes_arg"]), cfg.get("tasks"))
        for r in rows:
            key = f"{scene}:{protocol}:{r['id']}"
            s["n"][protocol] += 1
            s["episodes"] += 1
            s["searches"].append(r.get("searches", 0))
            s["timeouts"] += r.get("failure_kind") == "timeout"
            if protocol == "chains":
                s["lengths"][key] = r["completed"]
            else:
                s["outcomes"][key] = bool(r["success"])
    return out


def compare(settings: dict[str, dict], base: str, references: tuple[str, ...] = ()) -> list[dict]:
    from policy.stats import adjust, mcnemar, mean_ci, paired_bootstrap

    if base not in settings:
        raise ValueError(f"the base setting {base!r} has no run; settings: {', '.join(settings)}")
    b = settings[base]
    rows = []
    for label, s in settings.items():
        succ = {p: [v for k, v in s["outcomes"].items() if k.split(":")[1] == p] for p in SUCCESS}
        lengths = list(s["lengths"].values())
        row: dict[str, Any] = {
            "label": label, "spec": s["spec"], "kind": "base" if label == base else
            ("reference" if label in references else "candidate"),
            "complete": all(s["n"][p] >= s["planned"][p] for p in s["planned"]),
            "n": dict(s["n"]), "planned": dict(s["planned"]),
            **{p: {"successes": sum(v), "episodes": len(v)} for p, v in succ.items()},
            "both": {"successes": sum(s["outcomes"].values()), "episodes": len(s["outcomes"])},
            "chains": {"episodes": len(lengths), "mean_length": sum(lengths) / len(lengths) if lengths else None,
                       "ci95": list(mean_ci(lengths)) if len(lengths) > 1 else None},
            "searches_per_episode": sum(s["searches"]) / max(s["episodes"], 1),
            "timeouts": s["timeouts"], "episodes": s["episodes"]}
        if label != base:
            row["vs_base"] = mcnemar(s["outcomes"], b["outcomes"]) if s["outcomes"] and b["outcomes"] else None
            shared = sorted(set(s["lengths"]) & set(b["lengths"]))
            mine, theirs = {k: s["lengths"][k] for k in shared}, {k: b["lengths"][k] for k in shared}
            row["chains_vs_base"] = paired_bootstrap(mine, theirs) if len(shared) > 1 else None
        rows.append(row)
    cands = [r for r in rows if r["kind"] == "candidate" and r.get("vs_base")]
    for r, p in zip(cands, adjust([r["vs_base"]["p"] for r in cands])):
        r["vs_base"]["p_holm"] = p
    return rows


def choose(rows: list[dict], base: str, alpha: float = 0.05) -> dict[str, Any]:
    """The preset rule of results/experiments/search_ac.toml, fixed before its runs: a candidate that changes
    one field of the base joins when it solves more tasks + neutral episodes than the base with Holm p <
    ``alpha`` and its chains' mean length does not fall (the paired interval's upper end is above 0); the
    chosen preset is the base with every such field. Nothing is chosen while a row is partial."""
    from policy.config import parse_search

    if not all(r["complete"] for r in rows):
        return {"spec": None, "joined": [], "why": "not every setting is complete"}
    base_cfg = parse_search(base).as_dict()
    joined = []
    for r in rows:
        vs, ch = r.get("vs_base"), r.get("chains_vs_base")
        if r["kind"] != "candidate" or not vs:
            continue
        changed = {k: v for k, v in parse_search(r["spec"]).as_dict().items() if base_cfg.get(k) != v}
        if len(changed) != 1:
            continue  # the combination row is reported, not a candidate of the rule
        if vs["only_a"] > vs["only_b"] and vs.get("p_holm", 1.0) < alpha and (ch is None or ch["ci95"][1] > 0):
            joined.append(changed)
    if not joined:
        return {"spec": base, "joined": [], "why": f"no single-field candidate beat {base} by the rule"}
    from sim.specs import format_spec

    fields = {k: v for c in joined for k, v in c.items()}
    return {"spec": format_spec(base, fields), "joined": sorted(fields), "why": "the rule"}


def markdown(rows: list[dict], base: str, made_by: str, title: str) -> str:
    L = [f"# {title}", "", f"Made by `{made_by}` (raw numbers in the JSON beside this file). Each setting runs "
         "the same episodes: live in one of A, B, C and searching the other two, tasks (3 rollouts per task), "
         "neutral and chains per fold, train phrasings, seed 0 (development); **scene D is never run**. Success in "
         "%, 95 % Wilson intervals; chains: average subtasks completed, 95 % interval. Δ: this setting minus "
         f"`{base}` on the shared episodes (tasks and neutral pooled; chains: paired BCa interval); this / base: "
         "episodes only this setting (only the base) solved; p: McNemar's exact test, Holm-adjusted over the "
         "candidates (references unadjusted). A row marked (partial) holds fewer episodes than planned.", "",
         "| setting | kind | tasks | neutral | tasks + neutral | Δ (points) | this / base | p | chains | Δ chains "
         "| searches / episode | timeouts |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        t, n, both, ch = r["tasks"], r["neutral"], r["both"], r["chains"]
        vs, cvs = r.get("vs_base"), r.get("chains_vs_base")
        delta = pair = p = dch = ""
        if vs:
            delta = f"{100 * (vs['only_a'] - vs['only_b']) / vs['n']:+.1f}"
            pair = f"{vs['only_a']} / {vs['only_b']}"
            p = f"{vs.get('p_holm', vs['p']):.3g}" + ("" if "p_holm" in vs else " (unadj.)")
        if cvs:
            dch = f"{cvs['diff']:+.2f} [{cvs['ci95'][0]:+.2f}, {cvs['ci95'][1]:+.2f}]"
        chains = "-" if ch["mean_length"] is None else (
            f"{ch['mean_length']:.2f}" + (f" [{ch['ci95'][0]:.2f}, {ch['ci95'][1]:.2f}]" if ch["ci95"] else "")
            + f" ({ch['episodes']})")
        name = f"`{r['label']}`" + ("" if r["complete"] else " (partial)")
        L.append(f"| {name} | {r['kind']} | {_pct(t['successes'], t['episodes'])} | "
                 f"{_pct(n['successes'], n['episodes'])} | {_pct(both['successes'], both['episodes'])} | {delta} | "
                 f"{pair} | {p} | {chains} | {dch} | {r['searches_per_episode']:.0f} | "
                 f"{r['timeouts']} / {r['episodes']} |")
    c = choose(rows, base)
    L += ["", "**The preset by the rule** (results/experiments/search_ac.toml, fixed before the runs): "
          + (f"`{c['spec']}`" + (f" (joined: {', '.join(c['joined'])})" if c["joined"] else f"; {c['why']}")
             if c["spec"] else f"none yet: {c['why']}.")]
    return "\n".join(L) + "\n"


def experiment_report(runs: list[tuple[str, Path]], out: Path, options: dict[str, Any], made_by: str) -> list[Path]:
    """policy.experiment's ``search_ac`` report: ``out`` (Markdown) and its JSON."""
    from sim.cache import atomic_write_text

    base = options.get("base", "ours")
    refs = tuple(options.get("references", ()))
    rows = compare(collect(runs, options.get("labels")), base, refs)
    # planned runs with nothing kept yet (policy.experiment passes them): their settings are not complete
    labels = options.get("labels") or {}
    missing = [labels.get(name) or spec for name, spec in options.get("not_kept", ())]
    for r in rows:
        if r["label"] in missing:
            r["complete"] = False
            r["runs_not_kept"] = missing.count(r["label"])
    title = options.get("title", "Search settings on the A-C validation folds")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    js = out.with_suffix(".json")
    atomic_write_text(js, json.dumps({"made_by": made_by, "base": base, "rows": rows, "chosen": choose(rows, base)},
                                     indent=1) + "\n")
    atomic_write_text(out, markdown(rows, base, made_by, title))
    return [out, js]
