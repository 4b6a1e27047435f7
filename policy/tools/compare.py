"""python -m policy.tools.compare: segmenters side by side on one shared, seeded subset of every protocol.

    python -m policy.tools.compare runs/eval/hsv-tasks-ours-seed0 runs/eval/fastsam-tasks-ours-seed0 ... \\
        --subset tasks=3,neutral=100,chains=50 --out results/policy/segmenters.md --readme results/README.md

Runs of one protocol with the same seed hold the same episodes in the same places, whatever their
size: in the tasks protocol rollout j of each task (j < N per task) has the same start state and
instruction for every N, and neutral and chains episodes of a smaller run are a prefix of a larger
one (policy.protocols). So a full run of a cheap segmenter and a small run of a slow one can be
compared exactly on the episodes they share: the first ``k`` rollouts per task (tasks) or the first
``k`` episodes (neutral, chains). Every run of a protocol must agree on the seed, the search, the
step limit, the routing, the data set, the simulator and the live scene; a run that does not yet hold the
whole subset is shown as partial. Success rates come with 95 % Wilson intervals, the chains' average length with a 95 %
normal interval (it is the mean number of tasks completed in a row).

A run is named by its segmenter spec (``fastsam``); ``LABEL=FOLDER`` names it otherwise, e.g. to
set two weights of one segmenter side by side (``"fastsam (first weights)=runs/eval/..."``). Two
runs of one protocol under one name are refused.

Writes the Markdown table to ``--out``, a chart beside it (``<out stem>.png``), and with
``--readme`` the table between the markers of that file.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any

from policy.config import search_label
from policy.run_config import same_data
from policy.stats import mean_ci, wilson
from policy.summary import is_learned

DEFAULT_SUBSET = {"tasks": 3, "neutral": 100, "chains": 50}  # the built-in protocols' (others: give one)
MUST_AGREE = ("seed", "search", "max_steps", "routing", "data", "env", "scene")
# what a run's config means when it predates the key
IMPLIED = {"env": "calvin-like", "scene": "D"}
SEGMENTER_ORDER = ("hsv", "fastsam", "grounded", "oracle")
BEGIN, END = "<!-- policy.tools.compare: begin -->", "<!-- policy.tools.compare: end -->"


def _protocols() -> list[str]:
    from policy.protocols import list_protocols

    return list_protocols()


def _protocol(name: str):
    from policy.protocols import get_protocol

    return get_protocol(name)


def parse_subset(text: str) -> dict[str, int]:
    """``tasks=3,neutral=200,chains=100`` -> dict; a bad protocol or count is a ValueError naming it."""
    out: dict[str, int] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, eq, num = part.partition("=")
        if name not in _protocols():
            raise ValueError(f"--subset: unknown protocol {name!r}; choose from {', '.join(_protocols())}")
        try:
            k = int(num) if eq else -1
        except ValueError:
            k = -1
        if k < 1:
            raise ValueError(f"--subset: {part!r} needs a count >= 1, as in {name}={DEFAULT_SUBSET.get(name, 10)}")
        out[name] = k
    if not out:
        raise ValueError(f"--subset {text!r} names no protocol; e.g. tasks=3,neutral=200,chains=100")
    return out


def load_run(folder: str | Path) -> tuple[dict, list[dict]]:
    """(config, per-episode rows) of a run folder, live or kept (policy.run_folder.load_run)."""
    from policy.run_folder import load_run as load

    return load(folder)


def subset_ids(cfg: dict, k: int) -> tuple[set[int], int]:
    """The episode ids of a run that form the shared subset, and how many the subset has."""
    protocol = _protocol(cfg["protocol"])
    n = cfg.get("episodes_arg") or protocol.default_episodes
    try:
        ids = protocol.subset_ids(n, k, cfg.get("tasks"))
    except ValueError as e:
        raise ValueError(f"run {cfg.get('_folder')}: {e}") from None
    return ids, len(ids)


def summarize_subset(cfg: dict, rows: list[dict], k: int) -> dict[str, Any]:
    ids, planned = subset_ids(cfg, k)
    chosen = {r["id"]: r for r in rows if r["id"] in ids}  # last row of an id wins (a rerun replaces it)
    picked = list(chosen.values())
    n = len(picked)
    wins = sum(bool(r["success"]) for r in picked)
    out: dict[str, Any] = {"segmenter": cfg["segmenter"], "protocol": cfg["protocol"], "episodes": n,
                           "planned": planned, "complete": n == planned, "success_rate": wins / n if n else None,
                           "success_ci95": list(wilson(wins, n))}
    protocol = _protocol(cfg["protocol"])
    if protocol.per_task and cfg.get("tasks"):
        out["tasks"] = list(cfg["tasks"])
    if protocol.chained:
        lengths = [int(r["completed"]) for r in picked]
        mean = sum(lengths) / n if n else 0.0
        lo, hi = mean_ci(lengths)
        out["avg_len"] = mean
        out["avg_len_ci95"] = [max(0.0, lo), hi]
        out["rates"] = [sum(x >= j for x in lengths) / n if n else 0.0 for j in range(1, protocol.subtasks + 1)]
    # per episode id: (success, tasks completed in a row, first task), for the paired tests
    out["_outcomes"] = {r["id"]: (bool(r["success"]), int(r.get("completed", int(bool(r["success"])))),
                                  (r.get("tasks") or [None])[0]) for r in picked}
    return out


def paired_tests(summaries: list[dict]) -> list[dict]:
    """Every pair of runs of a protocol on the episodes both hold: an exact McNemar test of success
    (p Holm-adjusted over the protocol's pairs) and, for chains, a paired bootstrap interval of the
    difference in average length (confidence widened by Bonferroni over the pairs). ``b - a``."""
    from itertools import combinations

    from policy.stats import ALPHA, adjust, mcnemar, paired_bootstrap

    out: list[dict] = []
    for protocol in _protocols():
        group = [s for s in summaries if s["protocol"] == protocol and s["episodes"]]
        rows = []
        for a, b in combinations(group, 2):
            ids = sorted(set(a["_outcomes"]) & set(b["_outcomes"]))
            if not ids:
                continue
            oa, ob = a["_outcomes"], b["_outcomes"]
            m = mcnemar([oa[i][0] for i in ids], [ob[i][0] for i in ids])
            row = {"protocol": protocol, "a": a["segmenter"], "b": b["segmenter"], "paired": len(ids),
                   "partial": not (a["complete"] and b["complete"]),
                   "only_a": m["only_a"], "only_b": m["only_b"],
                   "diff": (m["only_b"] - m["only_a"]) / len(ids), "p": m["p"], "tasks": _task_gaps(ids, oa, ob)}
            rows.append(row)
        for row, q in zip(rows, adjust([r["p"] for r in rows])):
            row["p_holm"] = q
            row["significant"] = q < ALPHA
        if _protocol(protocol).chained and rows:
            level = 1 - ALPHA / len(rows)
            by = {s["segmenter"]: s for s in group}
            for row in rows:
                oa, ob = by[row["a"]]["_outcomes"], by[row["b"]]["_outcomes"]
                ids = sorted(set(oa) & set(ob))
                bs = paired_bootstrap([ob[i][1] for i in ids], [oa[i][1] for i in ids], confidence=level)
                row["avg_len_diff"] = bs["diff"]
                row["avg_len_ci"] = bs["ci95"]
                row["avg_len_confidence"] = level
                row["avg_len_significant"] = not bs["ci95"][0] <= 0.0 <= bs["ci95"][1]
        out += rows
    return out


def _task_gaps(ids: list[int], oa: dict, ob: dict, top: int = 3) -> list[dict]:
    """The (first) tasks on which two runs' success differs most over the shared episodes: most
    discordant successes first (a 9-of-10 gap before a 1-of-1 one), then the larger share."""
    from sim.tasks import TASKS

    per: dict[str, list[int]] = {}
    for i in ids:
        t = per.setdefault(oa[i][2], [0, 0, 0])
        t[0] += 1
        t[1] += oa[i][0]
        t[2] += ob[i][0]
    gaps = [{"task": t, "n": n, "a": sa, "b": sb} for t, (n, sa, sb) in per.items() if sa != sb and t is not None]
    order = {t: k for k, t in enumerate(TASKS)}
    gaps.sort(key=lambda g: (-abs(g["b"] - g["a"]), -abs(g["b"] - g["a"]) / g["n"],
                             order.get(g["task"], len(order)), g["task"]))
    return gaps[:top]


def pairs_table(pairs: list[dict]) -> str:
    """The paired tests as Markdown: success (McNemar) rows, chains' average length rows, and the tasks
    where each pair differs most."""
    if not pairs:
        return ""
    lines = ["| protocol | a vs b | paired episodes | a only / b only | b - a | p (exact McNemar) | Holm p "
             "| significant |",
             "|---|---|---|---|---|---|---|---|"]
    for r in pairs:
        paired = f"{r['paired']} (partial)" if r.get("partial") else str(r["paired"])
        lines.append(f"| {r['protocol']} | {r['a']} vs {r['b']} | {paired} | {r['only_a']} / {r['only_b']} | "
                     f"{100 * r['diff']:+.1f} points | {r['p']:.2g} | {r['p_holm']:.2g} | "
                     f"{'**yes**' if r['significant'] else 'no'} |")
    if any(r.get("partial") for r in pairs):
        lines += ["", "(partial): a run of the pair does not hold its whole subset yet; the pair is tested on the "
                      "episodes both hold, in the same Holm family as the complete pairs of its protocol."]
    chains = [r for r in pairs if "avg_len_diff" in r]
    if chains:
        level = chains[0]["avg_len_confidence"]
        lines += ["", f"Chains' average length, b - a, with a paired bootstrap interval (BCa) at {100 * level:.1f} % "
                      f"(95 % widened by Bonferroni over {len(chains)} pairs):", "",
                  "| a vs b | paired chains | b - a | interval | significant |", "|---|---|---|---|---|"]
        for r in chains:
            lo, hi = r["avg_len_ci"]
            lines.append(f"| {r['a']} vs {r['b']} | {r['paired']} | {r['avg_len_diff']:+.2f} | "
                         f"[{lo:+.2f}, {hi:+.2f}] | "
                         f"{'**yes**' if r['avg_len_significant'] else 'no'} |")
    gaps = [r for r in pairs if not _protocol(r["protocol"]).chained and r["tasks"]]
    if gaps:
        lines += ["", "Tasks where two rows differ most (successes of a / b over the shared episodes of that task):",
                  ""]
        for r in gaps:
            cells = ", ".join(f"{g['task']} {g['a']}/{g['b']} of {g['n']}" for g in r["tasks"])
            lines.append(f"- {r['protocol']}, {r['a']} vs {r['b']}: {cells}")
    return "\n".join(lines) + "\n"


def _searched(cfg: dict) -> str | None:
    return search_label(cfg.get("search"), cfg.get("search_config"))


def split_label(arg: str | Path) -> tuple[str | None, str | Path]:
    """``LABEL=FOLDER`` -> (LABEL, FOLDER); a plain folder (or one whose name holds ``=`` and exists)
    -> (None, folder)."""
    text = str(arg)
    if isinstance(arg, Path) or "=" not in text or Path(text).exists():
        return None, arg
    label, folder = text.split("=", 1)
    if not label.strip():
        raise ValueError(f"{text!r}: an empty label; write LABEL=FOLDER or just FOLDER")
    return label.strip(), folder


def compare(folders: list[str | Path], subset: dict[str, int]) -> list[dict]:
    """One subset summary per run whose protocol is in ``subset``; runs of a protocol must agree.
    A folder may be given as ``LABEL=FOLDER`` to name its row (default: its segmenter spec)."""
    found: dict[str, list[tuple[dict, list[dict]]]] = {}
    named: dict[tuple[str, str], str] = {}
    for arg in folders:
        label, f = split_label(arg)
        cfg, rows = load_run(f)
        cfg["_folder"] = str(f)
        learned = is_learned(cfg)
        cfg["_label"] = label or (cfg["policy"] if learned else cfg["segmenter"])
        if cfg["protocol"] not in subset:
            raise ValueError(f"{f}: protocol {cfg['protocol']!r} is not in --subset ({', '.join(subset)})")
        key = (cfg["_label"], cfg["protocol"])
        if key in named:
            raise ValueError(f"two {cfg['protocol']} runs named {cfg['_label']!r}: {named[key]} and {f}; "
                             f"name one with LABEL=FOLDER")
        named[key] = str(f)
        found.setdefault(cfg["protocol"], []).append((cfg, rows))
    out = []
    for protocol, runs in found.items():
        ref = runs[0][0]
        searching = [c for c, _ in runs if not is_learned(c)]
        for cfg, _ in runs[1:]:
            for key in MUST_AGREE:
                if key == "search":  # a learned policy has no search preset: the search policy's runs agree on it
                    first = searching[0] if searching else None
                    if first and cfg in searching and _searched(cfg) != _searched(first):
                        raise ValueError(f"{protocol} runs disagree on search: {first['_folder']} has "
                                         f"{_searched(first)!r}, {cfg['_folder']} has {_searched(cfg)!r}; compare "
                                         "runs of one setting")
                    continue
                mine, theirs = cfg.get(key, IMPLIED.get(key)), ref.get(key, IMPLIED.get(key))
                if mine != theirs:
                    raise ValueError(f"{protocol} runs disagree on {key}: {ref['_folder']} has {theirs!r}, "
                                     f"{cfg['_folder']} has {mine!r}; compare runs of one setting (runs in two "
                                     "simulators or scenes are not paired)")
            same = same_data(cfg, ref)
            if same is False:
                raise ValueError(f"{protocol} runs were made on different data: {ref['_folder']} and {cfg['_folder']} "
                                 "hold other data_identity (the data set's frames differ, e.g. rebuilt on another "
                                 "machine), so their episodes are not the same; compare runs made on one data set")
            if same is None and (cfg.get("data_identity") is None) != (ref.get("data_identity") is None):
                old, new = (cfg, ref) if cfg.get("data_identity") is None else (ref, cfg)
                raise ValueError(f"{old['_folder']} does not record which data set it ran on ({new['_folder']} does): "
                                 "rerun its policy.eval command on the data set it was made on (a finished run only "
                                 "re-reads its folder and records it), then compare")
            if _protocol(protocol).per_task and (cfg.get("tasks") or None) != (ref.get("tasks") or None):
                raise ValueError(f"tasks runs disagree on --tasks: {ref['_folder']} and {cfg['_folder']}")
        for cfg, rows in runs:
            s = summarize_subset(cfg, rows, subset[protocol])
            s["segmenter"] = cfg["_label"]
            s["policy"] = cfg.get("policy", "search")
            s["spec"] = cfg["policy"] if is_learned(cfg) else cfg["segmenter"]
            s["run"] = Path(cfg["_folder"]).name
            s["search"] = _searched(cfg)
            s["seed"] = cfg.get("seed")
            s["env"] = cfg.get("env", IMPLIED["env"])
            s["scene"] = cfg.get("scene", IMPLIED["scene"])
            out.append(s)
    order = {name: i for i, name in enumerate(SEGMENTER_ORDER)}
    out.sort(key=lambda s: (order.get(s["spec"].split(":")[0], len(order)), s["segmenter"],
                            _protocols().index(s["protocol"])))
    return out


def noun(summaries: list[dict]) -> str:
    """What the rows are: "segmenter" when every run is the search policy, else "run" (a learned policy's
    rows, or both kinds side by side)."""
    return "run" if any(map(is_learned, summaries)) else "segmenter"


def where(summaries: list[dict]) -> str:
    s = summaries[0]
    return f"calvin_env's scene {s['scene']}" if s["env"] == "calvin" else f"scene {s['scene']}"


def searched(summaries: list[dict]) -> str:
    """The search setting the runs share, as a phrase; the learned policies search nothing."""
    presets = list(dict.fromkeys(s["search"] for s in summaries if not is_learned(s)))
    learned = any(map(is_learned, summaries))
    text = ", ".join(f"search `{p}`" for p in presets)
    if learned:
        text += ("; " if text else "") + "the learned policy searches nothing"
    return text


def _cell(s: dict | None) -> str:
    if s is None:
        return "-"
    if not s["episodes"]:
        return f"(0 of {s['planned']})"
    lo, hi = s["success_ci95"]
    text = f"{100 * s['success_rate']:.1f} % [{100 * lo:.0f}, {100 * hi:.0f}]"
    if _protocol(s["protocol"]).chained:
        a, b = s["avg_len_ci95"]
        text = f"{s['avg_len']:.2f} [{a:.2f}, {b:.2f}]"
    return text + ("" if s["complete"] else f" (partial: {s['episodes']} of {s['planned']})")


def table(summaries: list[dict], subset: dict[str, int]) -> str:
    segs = list(dict.fromkeys(s["segmenter"] for s in summaries))
    by = {(s["segmenter"], s["protocol"]): s for s in summaries}
    protos = [p for p in _protocols() if p in subset]

    def head(p: str) -> str:
        proto = _protocol(p)
        if proto.per_task:  # runs of a protocol agree on --tasks
            rollouts = next((s["planned"] for s in summaries if s["protocol"] == p), 0)
            return f"{proto.title}: success ({subset[p]} per task, {rollouts} rollouts)"
        what = "average length" if proto.chained else "success"
        return f"{proto.title}: {what} ({subset[p]} {proto.unit})"

    chained = next((p for p in protos if _protocol(p).chained), None)
    lengths = f"{chained}: " + " / ".join(str(j) for j in range(1, _protocol(chained).subtasks + 1)) + " in a row" \
        if chained else None
    cols = [noun(summaries), *(head(p) for p in protos), *([lengths] if chained else [])]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    chains = chained is not None
    for seg in segs:
        ch = by.get((seg, chained))
        rates = " / ".join(f"{100 * r:.0f}" for r in ch["rates"]) + " %" if ch and ch["episodes"] else "-"
        cells = [seg, *(_cell(by.get((seg, p))) for p in protos), *([rates] if chains else [])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def chart(summaries: list[dict], subset: dict[str, int], path: Path, title: str | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    segs = list(dict.fromkeys(s["segmenter"] for s in summaries))
    by = {(s["segmenter"], s["protocol"]): s for s in summaries}
    rate_protos = [p for p in _protocols() if p in subset and not _protocol(p).chained]
    chained = next((p for p in _protocols() if p in subset and _protocol(p).chained), None)
    has_chains = chained is not None
    fig, axes = plt.subplots(1, 1 + has_chains, figsize=(5 + 3.5 * has_chains, 4), squeeze=False,
                             gridspec_kw={"width_ratios": [len(rate_protos) or 1] + [1] * has_chains})
    width = 0.8 / max(len(segs), 1)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ax = axes[0, 0]
    for k, seg in enumerate(segs):
        xs, ys, lo, hi = [], [], [], []
        for j, p in enumerate(rate_protos):
            s = by.get((seg, p))
            if s and s["episodes"]:
                xs.append(j + (k - (len(segs) - 1) / 2) * width)
                ys.append(100 * s["success_rate"])
                lo.append(max(0.0, 100 * (s["success_rate"] - s["success_ci95"][0])))
                hi.append(max(0.0, 100 * (s["success_ci95"][1] - s["success_rate"])))
        ax.bar(xs, ys, width, yerr=[lo, hi], capsize=3, color=colors[k % len(colors)], label=seg)
    ax.set_xticks(range(len(rate_protos)), [f"{p}\n({subset[p]}{' per task' if _protocol(p).per_task else ''})"
                                            for p in rate_protos])
    ax.set_ylabel("success % (95 % CI)")
    ax.set_ylim(0, 100)
    ax.set_title(title or f"single instructions, {where(summaries)}")
    # one legend under the axes (inside, it hid bars once there were five rows)
    ncol = min(len(segs), 3)
    rows = -(-len(segs) // ncol) if segs else 1
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    if has_chains:
        ax = axes[0, 1]
        for k, seg in enumerate(segs):
            s = by.get((seg, chained))
            if s and s["episodes"]:
                ax.bar(k, s["avg_len"], 0.7, yerr=[[max(0.0, s["avg_len"] - s["avg_len_ci95"][0])],
                                                   [max(0.0, s["avg_len_ci95"][1] - s["avg_len"])]],
                       capsize=3, color=colors[k % len(colors)])
        ax.set_xticks([])  # the bars' colours are the legend's
        ax.set_ylabel("average length (95 % CI)")
        ax.set_ylim(0, _protocol(chained).subtasks)
        ax.set_title(f"{chained} of {_protocol(chained).subtasks} ({subset[chained]})")
    fig.set_size_inches(fig.get_size_inches()[0], 4 + 0.2 * rows)
    fig.tight_layout(rect=(0, 0.055 * rows + 0.01, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(runs: list[str | Path], subset: dict[str, int], out: Path, made_by: str,
                 readme: Path | None = None, marker: str | None = None) -> dict:
    """Compare ``runs`` on ``subset`` and write the Markdown table to ``out``, its JSON and chart beside it
    (and the table between the markers of ``readme``: ``<!-- MARKER: begin -->`` / ``end``, by default
    this tool's); ``made_by`` is the command the report names. Returns the JSON written. A ValueError
    says why the runs cannot be compared."""
    from policy.tools.report import insert
    from sim.cache import atomic_write_text

    summaries = compare(runs, subset)
    out = Path(out)
    png = out.with_suffix(".png")
    def part(p: str) -> str:
        proto = _protocol(p)
        if proto.per_task:
            return f"the first {subset[p]} rollouts per task"
        return f"the first {subset[p]} {proto.unit}" if proto.chained else f"the first {subset[p]} {p} {proto.unit}"

    rows = noun(summaries)
    text = (f"Made by `{made_by}`. Each {rows} on the same episodes: "
            + ", ".join(part(p) for p in _protocols() if p in subset)
            + f" ({searched(summaries)}, seed {summaries[0]['seed']}); "
            f"95 % intervals in brackets.\n\n" + table(summaries, subset).rstrip()
            + f"\n\n![the {rows}s side by side on the shared subset]({png.name})\n")
    pairs = paired_tests(summaries)
    if pairs:
        text += ("\nPaired tests on the same episodes (b - a; success: exact McNemar test, p adjusted by Holm over "
                 "the pairs of each protocol):\n\n" + pairs_table(pairs))
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, f"# {rows.capitalize()}s compared on a shared subset ({where(summaries)})\n\n" + text)
    kept = [{k: v for k, v in x.items() if k != "_outcomes"} for x in summaries]
    report = {"runs": kept, "pairs": pairs}
    atomic_write_text(out.with_suffix(".json"), json.dumps(report, indent=1))
    chart(summaries, subset, png)
    if readme:
        import os

        rel = Path(os.path.relpath(png, Path(readme).parent))
        begin, end = (f"<!-- {marker}: begin -->", f"<!-- {marker}: end -->") if marker else (BEGIN, END)
        insert(Path(readme), text.replace(f"({png.name})", f"({rel})"), begin, end)
    return report


def experiment_report(runs: list[tuple[str, Path]], out: Path, options: dict[str, Any], made_by: str) -> list[Path]:
    """An experiment file's ``compare`` report (policy.experiment): ``runs`` are (run name, kept folder);
    options: ``subset`` (a table of protocol = count; default every protocol's default subset), ``labels``
    (run name -> row label; default the segmenter spec or the learned policy's name), ``readme``. Returns
    the text files written (the table and its JSON)."""
    labels = options.get("labels", {})
    subset = options.get("subset") or DEFAULT_SUBSET
    bad = [k for k, v in subset.items() if k not in _protocols() or not isinstance(v, int) or v < 1]
    if bad:
        raise ValueError(f"{out}: subset {subset}: {', '.join(bad)} must be protocols ({', '.join(_protocols())}) "
                         "with counts >= 1")
    folders = [f"{labels[name]}={folder}" if name in labels else str(folder) for name, folder in runs]
    readme = options.get("readme")
    report = write_report(folders, dict(subset), Path(out), made_by, Path(readme) if readme else None,
                          marker=options.get("marker"))
    if options.get("choose"):
        from sim.cache import atomic_write_text

        order = list(dict.fromkeys(labels.get(name, name) for name, _ in runs))
        atomic_write_text(Path(out), Path(out).read_text() + choice(report["runs"], order, options["choose"]))
    return [Path(out), Path(out).with_suffix(".json")]


def choice(summaries: list[dict], order: list[str], note: str = "") -> str:
    """A report's choice among its rows, by a rule fixed before the runs: the most successes over every
    protocol's episodes pooled; a tie goes to the row listed first (the simpler candidate)."""
    won: dict[str, list[int]] = {}
    for r in summaries:
        w = won.setdefault(r["segmenter"], [0, 0])
        w[0] += round(r["success_rate"] * r["episodes"]) if r["episodes"] else 0
        w[1] += r["episodes"]
    ranked = [k for k in order if k in won]
    best = max(ranked, key=lambda k: (won[k][0], -ranked.index(k)))
    lines = ["", "## The choice", "",
             "Rule: the most successes over every protocol's episodes pooled; a tie goes to the simpler candidate "
             "(listed first in the experiment file).", "",
             "| candidate | successes / episodes (pooled) |", "|---|---|"]
    lines += [f"| {k} | {won[k][0]} / {won[k][1]} |" for k in ranked]
    lines += ["", f"Chosen: **{best}**" + (f", {note}" if isinstance(note, str) and note else "") + "."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.compare", description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+",
                    help="policy.eval run folders (any protocols, any sizes); LABEL=FOLDER names a row")
    ap.add_argument("--subset", default=",".join(f"{k}={v}" for k, v in DEFAULT_SUBSET.items()),
                    help="the shared subset per protocol (default: %(default)s)")
    ap.add_argument("--out", default="results/policy/segmenters.md", help="Markdown table (default: %(default)s)")
    ap.add_argument("--readme", help="also put the table between the policy.tools.compare markers of this file")
    args = ap.parse_args(argv)
    cmd = "python -m policy.tools.compare " + shlex.join(argv if argv is not None else sys.argv[1:])
    out = Path(args.out)
    try:
        write_report(args.runs, parse_subset(args.subset), out, cmd, Path(args.readme) if args.readme else None)
    except ValueError as e:
        ap.error(str(e))
    print(f"wrote {out} and {out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
