"""python -m policy.tools.sweep: re-make the search preset's choices on the validation protocol (A-C only).

    python -m policy.tools.sweep --segmenter hsv                 # every field of `ours_dev`, one at a time
    python -m policy.tools.sweep --fields switch_margin,give_up  # a few fields
    python -m policy.tools.sweep --report-only                   # the report of what has run so far
    python -m policy.tools.sweep --redraw                        # the report from its JSON's kept outcomes

Each setting is the base preset (``--base``, default ``ours_dev``: the values first picked by looking
at scene D, which this sweep re-made; ``ours`` holds its result) with one field changed
(``ours_dev:switch_margin=0``); each runs the validation protocol (``policy.validate``: leave one of
A, B, C out, tasks and neutral, train phrasings, the development seed), in its own folder under
``--runs``, resumable. Every setting runs the same episodes, so each is compared with the base
on them with a paired test (McNemar's exact test on the episodes one setting solves and the
other does not). Per field the value with the highest pooled success is chosen (the base value
on a tie); then the base with every chosen value (the validated preset) runs too and is
compared with the base. Reference presets (``--references``, default paper and full) run beside
them for orientation. Scene D is never run.

Each setting's per-episode outcomes are kept in the report's JSON, so a sweep resumed on another
machine (its run folders gone) does not run a finished setting again when the protocol and the
data set (its manifest) are the same. The report (``--out``, default results/validation.md; its section between the
``policy.tools.sweep`` markers, so other sections of the file stay) with its JSON and a chart is
rewritten after every finished setting, so a long sweep can be read as it goes.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path
from typing import Any
from sim.defaults import DEFAULT_DATA, STEP_LIMIT

# field -> values tried beside the base's own; the fields the `ours_dev` preset chose by looking at D first
GRID: dict[str, tuple] = {
    "switch_margin": (0.0, 0.1, 0.2),  # 0.2 added after 0.1 beat the base (the grid's edge)
    "lost_search": (False,),
    "min_remaining": (0, 16),
    "give_up": (0, 6),
    "sticky_relative": (True,),
    "alpha": (0.8, 0.99),
    "threshold": (0.02, 0.05),
    "threshold_low": (0.001, 0.01),
    "low_score": (0.1, 0.3),
    "relative_score": (0.2, 0.5),
    "block_match": ("colour",),
}
REFERENCES = ("paper", "full")
BEGIN, END = "<!-- policy.tools.sweep: begin -->", "<!-- policy.tools.sweep: end -->"


def _fmt(v) -> str:
    return str(v).lower() if isinstance(v, bool) else str(v)


def spec_of(base: str, changes: dict[str, Any]) -> str:
    """``ours`` with ``{"alpha": 0.8}`` -> ``ours:alpha=0.8`` (options in field order)."""
    if not changes:
        return base
    name, _, rest = base.partition(":")
    opts = [o for o in rest.split(",") if o and o.partition("=")[0] not in changes]
    opts += [f"{k}={_fmt(v)}" for k, v in changes.items()]
    return f"{name}:{','.join(opts)}"


def settings(base: str, fields, references) -> list[dict[str, Any]]:
    """The settings of a sweep, in run order: the base, each field's values, the references."""
    from policy.config import parse_search

    cfg = parse_search(base)
    out = [{"name": base, "spec": base, "field": None, "value": None, "kind": "base"}]
    for f in fields:
        for v in GRID[f]:
            if getattr(cfg, f) != v:
                out.append({"name": spec_of(base, {f: v}), "spec": spec_of(base, {f: v}), "field": f, "value": v,
                            "kind": "variant"})
    out += [{"name": r, "spec": r, "field": None, "value": None, "kind": "reference"} for r in references]
    return out


def mcnemar(a: dict[str, bool], b: dict[str, bool]) -> dict[str, Any]:
    """Paired comparison of two settings on the episodes both finished: b's success minus a's, the
    discordant counts and McNemar's exact two-sided p (``policy.stats.mcnemar``)."""
    from policy.stats import mcnemar as exact_mcnemar

    m = exact_mcnemar(a, b)
    keys = sorted(set(a) & set(b))
    n = m["n"]
    return {"paired": n, "diff": (sum(b[k] for k in keys) - sum(a[k] for k in keys)) / n if n else None,
            "only_base": m["only_a"], "only_this": m["only_b"], "p": m["p"]}


def _status(folder: Path) -> dict[str, Any] | None:
    path = folder / "validation.json"
    return json.loads(path.read_text()) if path.is_file() else None


def collect_results(runs: Path, sets: list[dict], segmenter: str, seed: int, kept: dict | None = None) -> list[dict]:
    """Each setting with its validation summary (None before it ran) and its episode outcomes. A
    setting whose run folder is gone (another machine) but which the report kept complete (``kept``:
    spec -> row of an earlier report of the same protocol and data) is taken from the report."""
    from policy.validate import FOLDS, default_out, outcomes

    out = []
    for s in sets:
        folder = runs / default_out(segmenter, s["spec"], seed).name
        summary = _status(folder)
        row = (kept or {}).get(s["spec"])
        if not (summary and summary.get("complete")) and row and row.get("complete") and row.get("outcomes"):
            summary = {"complete": True, "smoke": row.get("smoke", False), "folds": list(row["per_fold"]),
                       "pooled": row["pooled"], "per_fold": {f: {"both": v} for f, v in row["per_fold"].items()}}
            out.append({**s, "folder": str(folder), "summary": summary, "kept": True,
                        "outcomes": {k: bool(v) for k, v in row["outcomes"].items()}})
            continue
        out.append({**s, "folder": str(folder), "summary": summary,
                    "outcomes": outcomes(folder, tuple(summary["folds"]) if summary else FOLDS)})
    return out


# sha-256 (lang.instructions.fingerprint) of lang/data/train.json up to commit fc1f829 (559 phrasings)
LEGACY_INSTRUCTIONS = "4dbaa069d6ae694e46a07c603d4dbabdec9b20911458ffd6410a03cdef2f3b3e"


def kept_rows(json_path: Path, protocol: dict, base_config: dict | None = None) -> dict[str, dict]:
    """spec -> row of the report at ``json_path`` when it was made with the same ``protocol`` (and, given
    ``base_config``, the same base preset's values: a spec names its changes to the base, so a preset
    whose values changed since gives every spec another meaning)."""
    if not json_path.is_file():
        return {}
    old = json.loads(json_path.read_text())
    if base_config is not None and old.get("base_config") is not None:
        from policy.config import SearchConfig

        defaults = SearchConfig().as_dict()  # fields added since the report was written take their defaults
        if {**defaults, **old["base_config"]} != {**defaults, **base_config}:
            return {}
    theirs, ours = dict(old.get("protocol") or {}), dict(protocol)
    # reports from before the train phrasings were fingerprinted were all made with this train.json
    theirs.setdefault("instructions", LEGACY_INSTRUCTIONS)
    if theirs.get("data_identity") is None or ours.get("data_identity") is None:
        theirs, ours = {k: v for k, v in theirs.items() if k != "data_identity"}, \
                       {k: v for k, v in ours.items() if k != "data_identity"}
    if theirs != ours:
        return {}
    return {r["spec"]: r for r in old.get("settings", [])}


def choose(results: list[dict], base_cfg) -> dict[str, Any]:
    """Per field: the value with the highest pooled success among the complete settings (base on a
    tie), or None while one of the field's settings is still incomplete."""
    base = next(r for r in results if r["kind"] == "base")
    chosen: dict[str, Any] = {}
    if not (base["summary"] and base["summary"].get("complete")):
        return {f: None for f in {r["field"] for r in results if r["field"]}}
    for f in dict.fromkeys(r["field"] for r in results if r["field"]):
        rows = [r for r in results if r["field"] == f]
        if not all(r["summary"] and r["summary"].get("complete") for r in rows):
            chosen[f] = None
            continue
        best_v, best = getattr(base_cfg, f), base["summary"]["pooled"]["both"]["rate"]
        for r in rows:
            rate = r["summary"]["pooled"]["both"]["rate"]
            if rate > best:
                best_v, best = r["value"], rate
        chosen[f] = best_v
    return chosen


def report(results: list[dict], base_spec: str, chosen: dict, validated: dict | None, command: str,
           md_path: Path, json_path: Path, protocol: dict | None = None) -> None:
    from policy.config import parse_search
    from sim.cache import atomic_write_text

    base = next(r for r in results if r["kind"] == "base")
    base_cfg = parse_search(base_spec)
    rows = []
    for r in [*results, *([validated] if validated else [])]:
        s = r["summary"]
        row = {k: r[k] for k in ("name", "spec", "field", "value", "kind", "folder")}
        if s:
            row["outcomes"] = {k: int(v) for k, v in sorted(r["outcomes"].items())}  # so a later run can pair with it
            row.update(complete=bool(s.get("complete")), smoke=bool(s.get("smoke")),
                       pooled={p: s["pooled"][p] for p in ("tasks", "neutral", "both")},
                       per_fold={f: s["per_fold"][f]["both"] for f in s["per_fold"]})
            if r is not base:
                row["vs_base"] = mcnemar(base["outcomes"], r["outcomes"])
        rows.append(row)
    payload = {"command": command, "protocol": protocol or {}, "base": base_spec, "base_config": base_cfg.as_dict(),
               "chosen": chosen,
               "validated_spec": validated["spec"] if validated else None, "settings": rows,
               "smoke": any(r.get("smoke") for r in rows)}
    atomic_write_text(json_path, json.dumps(payload, indent=1, default=_fmt) + "\n")
    chart = md_path.with_suffix(".png")
    _chart(rows, chart)
    from policy.tools.report import insert

    insert(md_path, markdown(payload, json_path, chart), BEGIN, END,
           title="# Validation: choices made on A, B, C alone (leave one scene out)")


def redraw(md_path: Path) -> Path:
    """Re-write the report's section at ``md_path`` from its JSON alone (the kept per-episode outcomes of
    every setting, the command and protocol it records): no run folder and no data set is read. What
    the regeneration test calls; returns the JSON's path."""
    json_path = md_path.with_suffix(".json")
    old = json.loads(json_path.read_text())
    results, validated = [], None
    for row in old["settings"]:
        r = {k: row[k] for k in ("name", "spec", "field", "value", "kind", "folder")}
        if row.get("outcomes") is None:
            r.update(summary=None, outcomes={})
        else:
            per_fold = {f: {"both": v} for f, v in row["per_fold"].items()}
            r.update(outcomes={k: bool(v) for k, v in row["outcomes"].items()},
                     summary={"complete": row["complete"], "smoke": row.get("smoke", False),
                              "pooled": row["pooled"], "per_fold": per_fold})
        if r["kind"] == "validated":
            validated = r
        else:
            results.append(r)
    report(results, old["base"], old["chosen"], validated, old["command"], md_path, json_path, old["protocol"])
    return json_path


def _pct(r) -> str:
    return f"{100 * r['rate']:.1f} [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]" if r["episodes"] else "-"


def markdown(p: dict, json_path: Path, chart: Path) -> str:
    base = next(r for r in p["settings"] if r["kind"] == "base")
    L = ["## The search preset's fields, one at a time", "",
         f"Made by `{p['command']}` (raw numbers: [{json_path.name}]({json_path.name})). Each setting runs the "
         "validation protocol (`policy.validate`): three folds, each live in one of A, B, C and searching the other "
         "two; per fold the tasks protocol (3 rollouts per task, from that scene's demonstrations, 102) and the "
         "neutral protocol (100); phrasings from the train set; seed 0 (development). **Scene D is never run.** "
         "Success in %, 95 % Wilson intervals in brackets. Δ: the setting's success minus the base's on the same "
         "episodes; base / this: episodes only the base (only this setting) solved; p: McNemar's exact test.", "",
         f"Base: `{p['base']}`. Rule: per field, the value with the highest pooled success (both protocols) is "
         "chosen, the base value on a tie; the validated preset is the base with every chosen value.", ""]
    if not base.get("complete"):
        L += ["**In progress**: the base has not finished yet; nothing is chosen.", ""]
    if p.get("smoke"):
        L += ["**SMOKE RUN**: fewer tasks, episodes or protocols than the validation protocol's floor.", ""]
    L += ["| setting | field = value | tasks | neutral | both | Δ both (points) | base / this | p |",
          "|---|---|---|---|---|---|---|---|"]
    for r in p["settings"]:
        if "pooled" not in r:
            L.append(f"| `{r['spec']}` | {r['field'] or r['kind']}"
                     f"{'' if r['field'] is None else ' = ' + _fmt(r['value'])} "
                     "| not run yet | | | | | |")
            continue
        v = r.get("vs_base")
        d = (f"{100 * v['diff']:+.1f}" if v and v["diff"] is not None else "")
        part = "" if r["complete"] else " (partial)"
        what = r["kind"] if r["field"] is None else f"{r['field']} = {_fmt(r['value'])}"
        L.append(f"| `{r['spec']}`{part} | {what} | {_pct(r['pooled']['tasks'])} | {_pct(r['pooled']['neutral'])} | "
                 f"**{_pct(r['pooled']['both'])}** | {d} | "
                 + (f"{v['only_base']} / {v['only_this']} | {v['p']:.3f} |" if v else " | |"))
    L += ["", "Per field, the chosen value (pending: a setting of that field has not finished):", "",
          "| field | base value | chosen | changed |", "|---|---|---|---|"]
    for f, v in p["chosen"].items():
        b = p["base_config"][f]
        L.append(f"| {f} | {_fmt(b)} | {'pending' if v is None else _fmt(v)} | "
                 f"{'' if v is None else ('**yes**' if v != b else 'no')} |")
    if p.get("validated_spec"):
        L += ["", f"The validated preset: `{p['validated_spec']}`."]
    L += ["", f"![pooled success per setting]({chart.name})"]
    return "\n".join(L) + "\n"


def _chart(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [r for r in rows if "pooled" in r and r["pooled"]["both"]["episodes"]]
    if not done:
        return
    fig, ax = plt.subplots(figsize=(7, 0.32 * len(done) + 1.2))
    ys = list(range(len(done)))[::-1]
    rates = [100 * r["pooled"]["both"]["rate"] for r in done]
    lo = [rates[i] - 100 * r["pooled"]["both"]["ci95"][0] for i, r in enumerate(done)]
    hi = [100 * r["pooled"]["both"]["ci95"][1] - rates[i] for i, r in enumerate(done)]
    colours = ["black" if r["kind"] == "base" else "tab:green" if r["kind"] == "validated" else
               "tab:grey" if r["kind"] == "reference" else "tab:blue" for r in done]
    ax.barh(ys, rates, xerr=[lo, hi], color=colours, alpha=0.8, capsize=2)
    ax.set_yticks(ys, [r["spec"] + ("" if r["complete"] else " (partial)") for r in done], fontsize=7)
    base = next((r for r in done if r["kind"] == "base"), None)
    if base:
        ax.axvline(100 * base["pooled"]["both"]["rate"], color="black", lw=0.8, ls="--")
    ax.set_xlabel("pooled success on A-C, leave one scene out (%), 95 % CI")
    ax.set_xlim(0, 100)
    fig.tight_layout()
    from sim.cache import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.sweep", description=__doc__.splitlines()[0])
    ap.add_argument("--segmenter", default="hsv")
    ap.add_argument("--base", default="ours_dev", help="the preset whose fields are swept (default ours_dev)")
    ap.add_argument("--fields", help=f"comma-separated fields (default all: {', '.join(GRID)})")
    ap.add_argument("--references", default=",".join(REFERENCES), help="presets run beside, for orientation")
    ap.add_argument("--runs", default="runs/validate", help="folder of the settings' validation folders")
    ap.add_argument("--tasks-per", type=int, default=3)
    ap.add_argument("--neutral", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--data", default=DEFAULT_DATA)
    ap.add_argument("--max-steps", type=int, default=STEP_LIMIT)
    ap.add_argument("--folds", default="A,B,C", help="policy.validate's folds (default A,B,C)")
    ap.add_argument("--protocols", default="tasks,neutral", help="policy.validate's protocols (default both)")
    ap.add_argument("--tasks", help="a subset of tasks (a quick look; the report then says SMOKE)")
    ap.add_argument("--out", default="results/validation.md")
    ap.add_argument("--report-only", action="store_true", help="write the report of what has run; run nothing")
    ap.add_argument("--redraw", action="store_true", help="re-write --out's section from its JSON alone (the kept "
                    "outcomes; no run folder or data set is read); run nothing")
    ap.add_argument("--train-fingerprint", help="the train phrasings' sha-256 (lang.instructions.fingerprint) the runs "
                    "were made with, when not today's lang/data/train.json (e.g. a sweep run from an older checkout)")
    return ap


def parse_args(argv=None) -> argparse.Namespace:
    return parser().parse_args(argv)


def _fail(msg: str) -> int:
    """Bad input: argparse's error (the usage, then the message naming the value and the choices; exit 2)."""
    parser().error(msg)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.redraw:
        if not Path(args.out).with_suffix(".json").is_file():
            return _fail(f"--redraw: {Path(args.out).with_suffix('.json')} does not exist (the JSON a sweep wrote)")
        print(f"{args.out}: redrawn from {redraw(Path(args.out))}")
        return 0
    from policy.config import parse_search

    fields = [f.strip() for f in args.fields.split(",") if f.strip()] if args.fields else list(GRID)
    bad = [f for f in fields if f not in GRID]
    if bad:
        return _fail(f"--fields: unknown field(s) {', '.join(bad)}; choose from {', '.join(GRID)}")
    refs = [r.strip() for r in args.references.split(",") if r.strip()]
    try:
        base_cfg = parse_search(args.base)
        for r in refs:
            parse_search(r)
    except ValueError as e:
        return _fail(str(e))
    sets = settings(args.base, fields, refs)
    runs, md = Path(args.runs), Path(args.out)
    given = list(sys.argv[1:] if argv is None else argv)
    if "--train-fingerprint" in given:  # a property of the runs, not an option of the command that makes them
        i = given.index("--train-fingerprint")
        del given[i:i + 2]
    given = [a for a in given if a != "--report-only" and not a.startswith("--train-fingerprint=")]
    command = "python -m policy.tools.sweep " + shlex.join(given)  # what makes the runs; --report-only only redraws
    from policy import validate

    def run(spec: str) -> int:
        """policy.validate of one setting, through its typed entry point (each fold a policy.runner config)."""
        out = runs / validate.default_out(args.segmenter, spec, args.seed).name
        argv = ["--segmenter", args.segmenter, "--search", spec, "--tasks-per", str(args.tasks_per), "--neutral",
                str(args.neutral), "--seed", str(args.seed), "--workers", str(args.workers), "--data", args.data,
                "--max-steps", str(args.max_steps), "--folds", args.folds, "--protocols", args.protocols,
                *(["--tasks", args.tasks] if args.tasks else []), "--out", str(out)]
        try:  # the command each validation folder records: the policy.validate run it is
            validate.validate(args.segmenter, spec, folds=args.folds, tasks_per=args.tasks_per, neutral=args.neutral,
                              protocols=args.protocols, seed=args.seed, data=args.data, workers=args.workers,
                              max_steps=args.max_steps, out=out, tasks=args.tasks,
                              command="python -m policy.validate " + shlex.join(argv))
        except ValueError as e:
            return _fail(str(e))
        return 0

    from policy.index import split_identity

    training = Path(args.data) / "training"
    from lang.instructions import fingerprint, load_train

    protocol = {"segmenter": args.segmenter, "tasks_per": args.tasks_per, "neutral": args.neutral, "seed": args.seed,
                "folds": args.folds, "protocols": args.protocols, "tasks": args.tasks, "max_steps": args.max_steps,
                "data_identity": split_identity(training) if training.is_dir() else None,
                "instructions": args.train_fingerprint or fingerprint(load_train())}  # episodes draw train phrasings
    kept = kept_rows(md.with_suffix(".json"), protocol, base_cfg.as_dict())

    def write() -> tuple[dict, dict | None]:
        results = collect_results(runs, sets, args.segmenter, args.seed, kept)
        chosen = choose(results, base_cfg)
        validated = None
        if chosen and all(v is not None for v in chosen.values()):
            changes = {f: v for f, v in chosen.items() if v != getattr(base_cfg, f)}
            if changes:
                spec = spec_of(args.base, changes)
                (validated,) = collect_results(runs, [{"name": spec, "spec": spec, "field": None, "value": None,
                                                       "kind": "validated"}], args.segmenter, args.seed, kept)
        report(results, args.base, chosen, validated, command, md, md.with_suffix(".json"), protocol)
        return chosen, validated

    def done(spec: str) -> bool:  # complete in its run folder, or kept complete by an earlier report
        (r,) = collect_results(runs, [{"name": spec, "spec": spec, "field": None, "value": None, "kind": "x"}],
                               args.segmenter, args.seed, kept)
        return bool(r["summary"] and r["summary"].get("complete") and r.get("kept"))

    if not args.report_only:
        for s in sets:
            if done(s["spec"]):
                print(f"{s['spec']}: kept complete in {md.with_suffix('.json')}; not run again", file=sys.stderr)
                continue
            rc = run(s["spec"])
            if rc != 0:
                return rc
            write()
        _, validated = write()
        if validated is not None and not done(validated["spec"]):
            rc = run(validated["spec"])
            if rc != 0:
                return rc
    chosen, validated = write()
    print(f"{md}: chosen {chosen}" + (f"; validated preset {validated['spec']}" if validated else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
