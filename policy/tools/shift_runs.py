"""python -m policy.tools.shift_runs: the policy's success under every visual shift, per segmenter, paired with clean.

    python -m policy.tools.shift_runs --segmenters hsv,oracle --search ours --seed 1          # run what is missing
    python -m policy.tools.shift_runs --segmenters hsv,oracle,grounded,fastsam --report-only  # write the report

For each segmenter: the neutral protocol (``--neutral`` episodes, default 100) clean and under every
shift of sim/shifts at severity 2, and the tasks protocol (``--tasks-per`` rollouts per task,
default 3) clean and under the ``--worst`` shifts that hurt masks most (default 3: the lowest mean
robustness of the non-privileged segmenters at severity 2 in results/shifts/masks.json, written by
segmenters.tools.bench_shifts, or named with ``--tasks-shifts``). Every run is an ordinary
policy.eval run folder under ``--runs`` (``<segmenter>-<protocol>-<shift>``): it streams, resumes and
refuses other settings. A shift run and its clean run hold the same episodes (the same seed), so
each shift is compared with clean by an exact McNemar test on the episodes both finished, with
Holm's correction over the shifts of one segmenter and protocol. Robustness is success under the
shift over clean success. Each segmenter is also paired with ``--versus`` (default hsv) under the
same shift on the same episodes (the difference in success, exact McNemar, Holm over the shifts), so
the report says where one holds up and the other breaks, and whether that is significant; a variant
(a spec with options, such as ``grounded:weights=sim_rand``) is paired the same way with its default
(``grounded``, the old weights) when both are among ``--segmenters``. Name the
tasks runs' shifts with ``--tasks-shifts`` once rows are added to masks.json later, so the worst three
do not move under runs already made.

Layout shifts beside the visual ones: every scene file of ``--layouts`` (default sim/layouts/*.json:
new positions of the button, switch, slider and drawer, block sizes and woods) as the live scene,
neutral protocol, for ``--layout-segmenters`` (default hsv,oracle). Their episodes are D's (the same
symbolic start states and instructions by id), so each layout is paired with D clean as a shift is.

Writes the policy section of ``--out`` (default results/shifts.md, between its markers),
``<out stem>/policy.json`` and a heat map of success and robustness per protocol
``<out stem>/policy_heatmap.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path
from sim.defaults import DEFAULT_DATA, STEP_LIMIT

BEGIN, END = "<!-- policy.tools.shift_runs: begin -->", "<!-- policy.tools.shift_runs: end -->"
PRIVILEGED = ("oracle",)


def worst_shifts(masks_json: Path, k: int) -> list[str]:
    """The ``k`` shifts (severity 2) with the lowest mean robustness of the non-privileged segmenters' masks."""
    if not masks_json.is_file():
        raise ValueError(f"{masks_json} is missing: run python -m segmenters.tools.bench_shifts first, or name the "
                         "shifts with --tasks-shifts")
    rows = json.loads(masks_json.read_text())["masks"]
    row = lambda r: (r.get("key") or [None, r["shift"]])[1]  # noqa: E731  (a layout's row is "layout <name>", clean)
    clean = {r["segmenter"]: r["iou"] for r in rows if row(r) == "clean"}
    score: dict[str, list[float]] = {}
    for r in rows:
        name, _, sev = row(r).partition(":")
        if sev != "2" or r["segmenter"].split(":")[0] in PRIVILEGED or r["segmenter"] not in clean:
            continue
        c = clean[r["segmenter"]]
        score.setdefault(name, []).append(sum(r["iou"][v] / c[v] for v in c if c[v]) / len(c))
    return sorted(score, key=lambda n: sum(score[n]) / len(score[n]))[:k]


def plan(segmenters, shifts, tasks_shifts, protocols=("neutral", "tasks")) -> list[tuple[str, str, str]]:
    """(segmenter, protocol, shift) of every run, in the order given, clean before the shifts."""
    out = []
    for seg in segmenters:
        if "neutral" in protocols:
            out += [(seg, "neutral", s) for s in ("clean", *shifts)]
        if "tasks" in protocols:
            out += [(seg, "tasks", s) for s in ("clean", *tasks_shifts)]
    return out


def header(spec: str) -> str:
    """A column title for a segmenter spec: ``grounded:weights=sim_rand`` -> ``grounded [weights=sim_rand]``."""
    from segmenters.registry import parse_spec

    name, options = parse_spec(spec)
    return name + (f" [{', '.join(f'{k}={v}' for k, v in options.items())}]" if options else "")


def layout_folder(runs: Path, seg: str, layout: Path) -> Path:
    from policy.run_folder import slug as _slug

    return runs / f"{_slug(seg)}-neutral-layout{Path(layout).stem}"


def folder(runs: Path, seg: str, protocol: str, shift: str) -> Path:
    from policy.run_folder import slug as _slug

    return runs / f"{_slug(seg)}-{protocol}-{_slug(shift)}"


def run_config(seg, protocol, shift, args, scene: str | None = None, out: Path | None = None):
    """The EvalConfig of one segmenter, protocol and shift (at severity 2), in the live scene D or ``scene``
    (a layout)."""
    from policy.eval_config import EvalConfig

    n = args.neutral if protocol == "neutral" else args.tasks_per
    cfg = EvalConfig(segmenter=seg, search=args.search, protocol=protocol, episodes=n, seed=args.seed,
                     shift=f"{shift}:2" if shift != "clean" else "clean", data=args.data, workers=args.workers,
                     max_steps=args.max_steps, out=str(out or folder(Path(args.runs), seg, protocol, shift)),
                     tasks=args.tasks if args.tasks and protocol == "tasks" else None)
    return cfg.with_(scene=scene) if scene else cfg


def outcome_row(res: dict[int, bool], **labels) -> dict:
    """A run's success (95 % Wilson interval) from its episodes' outcomes, with its labels."""
    from policy.stats import wilson

    n, k = len(res), sum(res.values())
    return {**labels, "episodes": n, "successes": k, "rate": k / n if n else None, "ci95": list(wilson(k, n))}


def pair_with_clean(row: dict, res: dict[int, bool], base: dict[int, bool]) -> bool:
    """Add to ``row`` the exact McNemar test against clean and the robustness with its 95 % paired
    bootstrap interval (``robustness_ci95``), on the episodes both finished; False when they share none."""
    from policy.stats import mcnemar, paired_ratio_bootstrap

    if not set(res) & set(base):
        return False
    ratio = paired_ratio_bootstrap(res, base)  # both pair the dicts on their shared episode ids
    row.update(paired=mcnemar(base, res), robustness=ratio and ratio["ratio"], robustness_ci95=ratio and ratio["ci95"])
    return True


def _star(row: dict) -> str:
    """``*`` where a paired comparison is significant at 5 % after Holm, else nothing."""
    return "*" if row["paired"]["p_holm"] < 0.05 else ""


def holm(group: list[dict]) -> None:
    """Holm-corrected p-values of a group of paired rows (the shifts of one segmenter and protocol)."""
    from policy.stats import adjust

    for row, p in zip(group, adjust([r["paired"]["p"] for r in group])):
        row["paired"]["p_holm"] = p


def collect_layouts(runs: Path, segmenters, layouts) -> list[dict]:
    """Per segmenter and layout: neutral success, paired with the segmenter's clean neutral run in D."""
    rows = []
    for seg in segmenters:
        base = _outcomes(folder(runs, seg, "neutral", "clean"))
        group = []
        for lay in layouts:
            res = _outcomes(layout_folder(runs, seg, lay))
            row = outcome_row(res, segmenter=seg, protocol="neutral", layout=Path(lay).stem)
            if pair_with_clean(row, res, base):
                group.append(row)
            rows.append(row)
        holm(group)
    return rows


def cell(r: dict | None, planned: int) -> str:
    """A table cell: success %, robustness (``*``: significant after Holm), and how far a run still going is."""
    if r is None or not r["episodes"]:
        return "-"
    c = f"{100 * r['rate']:.0f}"
    if r.get("robustness") is not None:
        ci = r.get("robustness_ci95")
        c += (f" (x{r['robustness']:.2f}{_star(r)}"
              + (f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci and ci[0] < ci[1] else "") + ")")
    if r["episodes"] < planned:
        c += f" [{r['episodes']} of {planned}]"
    return c


def layouts_markdown(rows: list[dict], segmenters, args) -> str:
    if not rows:
        return ""
    names = list(dict.fromkeys(r["layout"] for r in rows))
    L = ["### layouts (neutral)", "", f"Each layout of `{args.layouts}` as the live scene, {args.neutral} neutral "
         "episodes (D's, by id); robustness and `*` against D clean as above.", "",
         "| layout | " + " | ".join(map(header, segmenters)) + " |", "|---|" + "---|" * len(segmenters)]
    for name in names:
        cells = []
        for seg in segmenters:
            r = next((x for x in rows if x["segmenter"] == seg and x["layout"] == name), None)
            cells.append(cell(r, args.neutral))
        L.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(L) + "\n"


def collect(runs: Path, segmenters, protocols: dict[str, list[str]]) -> list[dict]:
    rows = []
    for seg in segmenters:
        for protocol, shifts in protocols.items():
            base = _outcomes(folder(runs, seg, protocol, "clean"))
            group = []
            for shift in ("clean", *shifts):
                res = _outcomes(folder(runs, seg, protocol, shift))
                row = outcome_row(res, segmenter=seg, protocol=protocol, shift=shift)
                if shift != "clean" and pair_with_clean(row, res, base):
                    group.append(row)
                rows.append(row)
            holm(group)
    return rows


def _against(ref: dict[int, bool], res: dict[int, bool], **labels) -> dict | None:
    """A row of ``res`` against ``ref`` on the episodes both finished (None when they share none): the
    difference in success, its paired bootstrap interval (95 %, BCa) and the exact McNemar test."""
    from policy.stats import mcnemar, paired_bootstrap

    if not set(ref) & set(res):
        return None
    bs = paired_bootstrap(res, ref)  # both pair the dicts on their shared episode ids
    return {**labels, "diff": bs["diff"], "ci95": bs["ci95"], "paired": mcnemar(ref, res)}


def _outcomes(path: Path) -> dict[int, bool]:
    from policy.validate import read_fold

    return {r["id"]: bool(r["success"]) for r in read_fold(path)}


def other_data(folders, reference: dict | None = None) -> list[tuple[Path, str]]:
    """The run folders (of those that exist) made on other data than ``reference`` (a data_identity;
    None: the first folder's), as (folder, its training manifest), so that no pairing in the report
    joins episodes of two data sets: the same episode ids then start from other demonstrations."""
    from policy.run_config import same_data

    out = []
    for f in folders:
        cfg_path = Path(f) / "config.json"
        if not cfg_path.is_file():
            continue
        cfg = json.loads(cfg_path.read_text())
        if reference is None:
            reference = cfg.get("data_identity")
            continue
        if same_data(cfg, {"data_identity": reference}) is False:
            out.append((Path(f), _manifest(cfg) or "?"))
    return out


def data_build(folders) -> str | None:
    """The training manifest (8 characters) of the data set the first existing run of ``folders`` read."""
    for f in folders:
        cfg_path = Path(f) / "config.json"
        if cfg_path.is_file():
            return _manifest(json.loads(cfg_path.read_text()))
    return None


def _manifest(cfg: dict) -> str | None:
    """A run config's training manifest, its first 8 characters (None when it names none)."""
    m = ((cfg.get("data_identity") or {}).get("training") or {}).get("manifest")
    return str(m)[:8] if m else None


def versus(runs: Path, segmenters, protocols: dict[str, list[str]], reference: str, layouts=()) -> list[dict]:
    """Each segmenter against ``reference`` on the same episodes, per protocol and shift (clean too):
    the difference in success and the exact McNemar test, Holm-corrected over the shifts of one
    segmenter and protocol. Where one holds up under a shift and the other breaks, this says so.
    ``layouts``: also each layout scene, as neutral rows ``layout <name>``, a Holm family of their own."""
    families = [[(protocol, shift, lambda seg, p=protocol, s=shift: folder(runs, seg, p, s))
                 for shift in ("clean", *shifts)] for protocol, shifts in protocols.items()]
    if layouts:
        families.append([("neutral", f"layout {Path(lay).stem}", lambda seg, lay=lay: layout_folder(runs, seg, lay))
                         for lay in layouts])
    out = []
    if reference not in segmenters:
        return out
    for seg in segmenters:
        if seg == reference:
            continue
        for family in families:
            group = [r for protocol, shift, at in family
                     if (r := _against(_outcomes(at(reference)), _outcomes(at(seg)), segmenter=seg,
                                       reference=reference, protocol=protocol, shift=shift))]
            holm(group)
            out += group
    return out


def versus_markdown(rows: list[dict], segmenters, reference: str, planned: dict[str, int] | None = None) -> str:
    """Per protocol a table of success differences from ``reference`` in points (``*``: Holm p < 0.05);
    a pair still short of its ``planned`` episodes shows how many it shares."""
    intro = (f"Each segmenter's success minus {reference}'s on the same episodes and shift, in points, with its 95 % "
             "paired bootstrap interval (BCa) in square brackets (one comparison's: not widened for the shifts of a "
             "family, so it can exclude 0 without a `*`); in round brackets the episodes only it solved / only "
             f"{reference} solved; `*`: exact McNemar p < 0.05 after Holm over the shifts of one segmenter and "
             "protocol (the layouts, live scenes of their own, a family apart).")
    columns = [(s, reference, header(s)) for s in segmenters if s != reference]
    return _diff_tables(rows, columns, f"### against {reference}", intro, planned)


def default_of(spec: str) -> str:
    """The spec a variant's options are left off: ``grounded:weights=sim_rand`` -> ``grounded`` (itself if none)."""
    from segmenters.registry import parse_spec

    return parse_spec(spec)[0]


def variants(segmenters) -> list[tuple[str, str]]:
    """(variant, its default) for every segmenter given with options whose default is given too."""
    return [(s, d) for s in segmenters if (d := default_of(s)) != s and d in segmenters]


def variants_markdown(rows: list[dict], pairs, planned: dict[str, int] | None = None) -> str:
    """The table of each variant (retrained weights, say) against its default on the same episodes and shift."""
    intro = ("Each variant's success minus its default's (the segmenter without options: the old weights of a "
             "retrained one) on the same episodes and shift, in points, as in the table above: its paired bootstrap "
             "interval, the episodes only the variant / only the default solved, `*` after Holm over the shifts "
             "of one pair and protocol.")
    columns = [(v, d, f"{header(v)} − {header(d)}") for v, d in pairs]
    return _diff_tables(rows, columns, "### variants against their defaults", intro, planned)


def _diff_tables(rows: list[dict], columns, title: str, intro: str, planned: dict[str, int] | None) -> str:
    """Per protocol a table of ``versus`` rows, one column per (segmenter, reference, title)."""
    L = []
    for protocol in ("neutral", "tasks"):
        prot = [r for r in rows if r["protocol"] == protocol]
        if not prot:
            continue
        if not L:
            L += [title, "", intro, ""]
        L += [f"{protocol}:", "", "| shift | " + " | ".join(t for _, _, t in columns) + " |",
              "|---|" + "---|" * len(columns)]
        for shift in dict.fromkeys(r["shift"] for r in prot):
            cells = []
            for seg, ref, _ in columns:
                r = next((x for x in prot if x["segmenter"] == seg and x["reference"] == ref and x["shift"] == shift),
                         None)
                short = r is not None and r["paired"]["n"] < (planned or {}).get(protocol, 0)
                cells.append("-" if r is None else
                             f"{100 * r['diff']:+.0f}{_star(r)} "
                             + (f"[{100 * r['ci95'][0]:+.0f}, {100 * r['ci95'][1]:+.0f}] " if "ci95" in r else "")
                             + f"({r['paired']['only_b']} / {r['paired']['only_a']})"
                             + (f", {r['paired']['n']} of {planned[protocol]} so far" if short else ""))
            L.append(f"| {shift} | " + " | ".join(cells) + " |")
        L.append("")
    return "\n".join(L)


def markdown(rows: list[dict], segmenters, command: str, args, tasks_shifts, planned: dict[str, int],
             build: str | None = None, heatmap_link: str | None = None) -> str:
    L = ["## The policy under visual shifts", "",
         f"Made by `{command}`. Scene D, seed {args.seed}, search `{args.search}`"
         + (f", data build {build}" if build else "") + "; every shift at severity 2. Neutral: "
         f"{args.neutral} episodes; tasks: {args.tasks_per} per task, on the shifts that hurt masks most "
         f"({', '.join(tasks_shifts)}). A cell: success % (robustness: success under the shift over clean success on "
         "the same episodes, with its 95 % paired bootstrap interval in square brackets, none where every episode "
         "ended alike; the interval is one comparison's, not widened for the shifts of a family, so it can exclude 1 "
         "without a `*`); `*` marks a difference from clean significant at 5 % by an exact McNemar test, Holm-"
         "corrected over the shifts of one segmenter and protocol. "
         "A run still going shows how many episodes it holds.", ""]
    for protocol in ("neutral", "tasks"):
        prot = [r for r in rows if r["protocol"] == protocol]
        if not prot:
            continue
        shifts = list(dict.fromkeys(r["shift"] for r in prot))
        L += [f"### {protocol}", "", "| shift | " + " | ".join(map(header, segmenters)) + " |",
              "|---|" + "---|" * len(segmenters)]
        for shift in shifts:
            cells = []
            for seg in segmenters:
                r = next((x for x in prot if x["segmenter"] == seg and x["shift"] == shift), None)
                cells.append(cell(r, planned[protocol]))
            L.append(f"| {shift} | " + " | ".join(cells) + " |")
        L.append("")
    if heatmap_link and rows:  # the chart draws the neutral protocol, or tasks where no neutral run is
        L += [f"![success and robustness per segmenter and shift]({heatmap_link})", ""]
    return "\n".join(L)


def heatmap(rows: list[dict], segmenters, path: Path, planned: dict[str, int] | None = None) -> None:
    """Per protocol (neutral above tasks), two panels per segmenter and shift: success (clean
    included), and robustness (success under the shift over clean success, ``*`` where the change
    from clean is significant after Holm), so a ratio above 1 that comes from a low clean run shows
    as such. A run still short of its ``planned`` episodes shows how many it holds under its value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sim.cache import atomic_path

    grids = []
    for protocol in ("neutral", "tasks"):
        prot = [r for r in rows if r["protocol"] == protocol]
        shifts = list(dict.fromkeys(r["shift"] for r in prot if r["shift"] != "clean"))
        if not shifts:
            continue
        success = np.full((len(shifts) + 1, len(segmenters)), np.nan)
        robust = np.full((len(shifts), len(segmenters)), np.nan)
        notes: dict[tuple[int, int, int], str] = {}  # (panel, row, column): what is written under the value
        for r in prot:
            j = segmenters.index(r["segmenter"])
            i = 0 if r["shift"] == "clean" else shifts.index(r["shift"]) + 1
            if r.get("rate") is not None:
                success[i, j] = 100 * r["rate"]
            if r["episodes"] < (planned or {}).get(protocol, 0):
                notes[0, i, j] = f"\n{r['episodes']} of {planned[protocol]}"
            if i and r.get("robustness") is not None:
                robust[i - 1, j] = r["robustness"]
                notes[1, i - 1, j] = _star(r) + notes.get((0, i, j), "")
        grids.append((protocol, shifts, success, robust, notes))
    if not grids:
        return
    heights = [len(g[1]) + 1 for g in grids]
    fig, axes = plt.subplots(len(grids), 2, figsize=(2.4 + 2.6 * len(segmenters), 1.0 + 0.38 * sum(heights)),
                             gridspec_kw={"height_ratios": heights}, squeeze=False)
    for row_axes, (protocol, shifts, success, robust, notes) in zip(axes, grids):
        panels = ((success, ["clean"] + [f"{s}:2" for s in shifts], 100, "{:.0f}", "success %"),
                  (robust, [f"{s}:2" for s in shifts], 1.2, "{:.2f}", "under shift / clean"))
        for k, (ax, (grid, labels, vmax, fmt, label)) in enumerate(zip(row_axes, panels)):
            im = ax.imshow(grid, cmap="RdYlGn", vmin=0, vmax=vmax, aspect="auto")
            ax.set_xticks(range(len(segmenters)), [header(x).replace(" [", "\n[") for x in segmenters], fontsize=7)
            ax.set_yticks(range(len(labels)), labels, fontsize=8)
            for i, j in zip(*np.nonzero(np.isfinite(grid))):
                note = notes.get((k, i, j), "")
                ax.text(j, i, fmt.format(grid[i, j]) + note, ha="center", va="center",
                        fontsize=6 if "\n" in note else 7)
            fig.colorbar(im, ax=ax, label=label)
        row_axes[0].set_title(f"{protocol} protocol, scene D: success", fontsize=9)
        row_axes[1].set_title(f"{protocol}: robustness against clean on the same episodes (* significant, Holm)",
                              fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def experiment_report(runs: list[tuple[str, Path]], out: Path, options: dict, made_by: str) -> list[Path]:
    """An experiment file's ``shift_runs`` report (policy.experiment): the report of the kept runs ``runs``
    (run name, kept folder; all in one folder, named as this tool names them), written to ``out`` (its
    policy section) and ``<out stem>/policy.json`` and the heat map. ``options``: this tool's report
    settings by their long names (segmenters, tasks_shifts, search, seed, neutral, tasks_per, shifts,
    layouts, layout_segmenters, versus, protocols), lists or comma-separated text. Returns the text files
    written."""
    folders = {Path(f).parent for _, f in runs}
    if len(folders) != 1:
        raise ValueError(f"{out}: a shift_runs report reads runs of one folder, got {sorted(map(str, folders))}")
    argv = []
    for key, value in options.items():
        text = ",".join(map(str, value)) if isinstance(value, list) else str(value)
        argv += [f"--{key.replace('_', '-')}", text]
    if main([*argv, "--runs", str(folders.pop()), "--out", str(out), "--report-only"], made_by=made_by) != 0:
        raise ValueError(f"{out}: the shift_runs report could not be written (see above)")
    return [Path(out), Path(out).with_suffix("") / "policy.json"]


def main(argv=None, made_by: str | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.shift_runs", description=__doc__.splitlines()[0])
    ap.add_argument("--segmenters", default="hsv,oracle,grounded,fastsam")
    ap.add_argument("--search", default="ours")
    ap.add_argument("--seed", type=int, default=1, help="episode seed (default 1: the reported seed)")
    ap.add_argument("--neutral", type=int, default=100)
    ap.add_argument("--tasks-per", type=int, default=3)
    ap.add_argument("--shifts", default="all", help="comma-separated shifts for the neutral runs (default: every one)")
    ap.add_argument("--worst", type=int, default=3, help="tasks runs on this many worst shifts for masks (default 3)")
    ap.add_argument("--tasks-shifts", help="name the tasks runs' shifts instead of --worst")
    ap.add_argument("--masks", default="results/shifts/masks.json", help="segmenters.tools.bench_shifts' JSON")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--max-steps", type=int, default=STEP_LIMIT)
    ap.add_argument("--protocols", default="neutral,tasks", help="neutral, tasks or both (default both)")
    ap.add_argument("--tasks", help="the tasks runs on a comma-separated subset of tasks (a quick look)")
    ap.add_argument("--data", default=DEFAULT_DATA)
    ap.add_argument("--runs", default="runs/shifts")
    ap.add_argument("--out", default="results/shifts.md")
    ap.add_argument("--layouts", default="sim/layouts/*.json", help="scene files run as layout shifts (a glob or "
                    "comma-separated paths; 'none' for none)")
    ap.add_argument("--layout-segmenters", default="hsv,oracle", help="segmenters of the layout runs")
    ap.add_argument("--versus", default="hsv", help="the segmenter every other one is paired with per shift "
                    "(default hsv, the paper's)")
    ap.add_argument("--report-only", action="store_true", help="write the report of what has run; run nothing")
    args = ap.parse_args(argv)
    from segmenters.registry import from_spec
    from sim.shift_spec import CLEAN, list_shifts, load_shift

    segmenters = [s.strip() for s in args.segmenters.split(",") if s.strip()]
    try:
        for s in segmenters:
            from_spec(s)
        shifts = [n for n in list_shifts() if n != CLEAN] if args.shifts == "all" else \
            [s.strip() for s in args.shifts.split(",") if s.strip()]
        for s in shifts:
            load_shift(s)
        tasks_shifts = ([s.strip() for s in args.tasks_shifts.split(",") if s.strip()] if args.tasks_shifts
                        else worst_shifts(Path(args.masks), args.worst))
        for s in tasks_shifts:
            load_shift(s)
    except ValueError as e:
        ap.error(str(e))
    try:
        from_spec(args.versus)  # one not among --segmenters pairs nothing
    except ValueError as e:
        ap.error(f"--versus {args.versus!r}: {e}")
    protocols = [x.strip() for x in args.protocols.split(",") if x.strip()]
    if not protocols or any(x not in ("neutral", "tasks") for x in protocols):
        ap.error(f"--protocols {args.protocols!r}: choose from neutral, tasks")
    for name in ("neutral", "tasks_per", "workers", "max_steps"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    import glob

    layouts = [] if args.layouts == "none" else sorted(
        {str(x) for part in args.layouts.split(",") for x in (glob.glob(part.strip()) or [part.strip()])
         if part.strip()})
    layout_segs = [s.strip() for s in args.layout_segmenters.split(",") if s.strip()] if layouts else []
    try:
        from policy.protocols import scene_name

        for lay in layouts:
            scene_name(lay)
        for s in layout_segs:
            from_spec(s)
    except (ValueError, FileNotFoundError) as e:
        ap.error(f"--layouts: {e}")
    command = made_by or "python -m policy.tools.shift_runs " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    runs, out = Path(args.runs), Path(args.out)
    every = [folder(runs, seg, protocol, shift) for seg, protocol, shift in
             plan(list(dict.fromkeys([*segmenters, args.versus])), shifts, tasks_shifts, protocols)]
    every += [layout_folder(runs, seg, lay) for seg in layout_segs for lay in layouts]
    if args.report_only:
        mixed = other_data(every)
    else:
        from policy.run_config import data_identity

        try:
            mixed = other_data(every, data_identity(args.data))
        except FileNotFoundError as e:
            ap.error(f"--data {args.data!r}: {e}")
    if mixed:
        shown = ", ".join(f"{f} ({m})" for f, m in mixed[:4]) + (f" and {len(mixed) - 4} more"
                                                                 if len(mixed) > 4 else "")
        print(f"shift_runs: runs under {runs} were made on other data than "
              f"{'the first run' if args.report_only else args.data}: {shown}; a shift's episodes are paired by id "
              "with clean and with --versus, which needs one data set: give the --data they were made on, or "
              "another --runs", file=sys.stderr)
        return 2

    def write() -> None:
        from sim.cache import atomic_write_text, insert_between_markers

        by_protocol = {k: v for k, v in (("neutral", shifts), ("tasks", tasks_shifts)) if k in protocols}
        rows = collect(runs, segmenters, by_protocol)
        vs_rows = versus(runs, segmenters, by_protocol, args.versus)
        lay_rows = collect_layouts(runs, layout_segs, layouts) if "neutral" in protocols else []
        if "neutral" in protocols:
            vs_rows += [r for r in versus(runs, layout_segs, {}, args.versus, layouts) if r["segmenter"] in segmenters]
        stem = out.with_suffix("")
        from sim.tasks import TASKS
        ntasks = len(args.tasks.split(",")) if args.tasks else len(TASKS)
        planned = {"neutral": args.neutral, "tasks": args.tasks_per * ntasks}
        text = markdown(rows, segmenters, command.replace(" --report-only", ""), args, tasks_shifts, planned,
                        data_build(every), f"{stem.name}/policy_heatmap.png")
        text += "\n" + versus_markdown(vs_rows, segmenters, args.versus, planned) if vs_rows else ""
        pairs = variants(segmenters)
        var_rows = [r for v, d in pairs for r in versus(runs, [d, v], by_protocol, d)]
        text += "\n" + variants_markdown(var_rows, pairs, planned) if var_rows else ""
        insert_between_markers(out, text + "\n" + layouts_markdown(lay_rows, layout_segs, args), BEGIN, END,
                               title="# Visual shifts\n")
        stem.mkdir(parents=True, exist_ok=True)
        atomic_write_text(stem / "policy.json", json.dumps({"command": command, "tasks_shifts": tasks_shifts,
                                                            "rows": rows, "versus": vs_rows,
                                                            "variants": var_rows, "layouts": lay_rows},
                                                           indent=1) + "\n")
        heatmap(rows, segmenters, stem / "policy_heatmap.png", planned)

    if not args.report_only:
        from policy.eval_config import ConfigError
        from policy.runner import run_eval

        configs = [run_config(seg, protocol, shift, args) for seg, protocol, shift in
                   plan(segmenters, shifts, tasks_shifts, protocols)]
        if "neutral" in protocols:
            configs += [run_config(seg, "neutral", "clean", args, scene=lay, out=layout_folder(runs, seg, lay))
                        for seg in layout_segs for lay in layouts]
        for cfg in configs:
            try:
                run_eval(cfg)
            except ConfigError as e:
                ap.error(str(e))
            write()
    write()
    print(f"wrote the policy section of {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
