"""python -m policy.tools.bench_search: how long one search takes, naive and packed, paper subset and all frames.

One search scores one live frame (both views) against every candidate frame of the routed task
and takes the best. The candidates are what ``SearchPolicy`` searches under a preset:

- ``paper``: the paper's setting (20 % of each task and scene's windows, offsets 0, 4, ..., 64);
- ``all``: every frame of every window of the task (fraction 1, stride 1, no offset limit).

Implementations, all on masks already in memory (the paper's code re-read and re-segmented the
files at every search, which none of these do):

- ``naive``: frame by frame, boolean masks, one ``similarity_naive`` call per candidate;
- ``packed-full``: bit-packed masks, AND + popcount over all words of every candidate;
- ``packed``: ``similarity``: the same, over the live mask's word range only, every candidate;
- ``pruned-area``: ``best_match`` with bounds from the mask areas alone: ``packed`` on the
  candidates whose bound could reach the best score (branch and bound);
- ``pruned-spans``: the same, with bounds from the areas and the masks' word spans (an object in
  other rows cannot overlap);
- ``pruned``: the policy's ``best_match``: the same, after first scoring the candidates nearest the
  live mask's area and bounding only those whose area could reach that score (``AreaOrder``); every
  pruned search gives the same best match as ``packed`` on every query.

Queries are stored frames of the task's windows (real masks of the task's object); every implementation \
answers the same queries, and their best matches are
checked to agree. Growth with data size: the ``all`` candidates tiled 1x, 2x, 5x, 10x. Runs on
one core (pinned where the OS allows). Writes a JSON file and a section of results/performance.md.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from policy.similarity import AreaOrder, best_match, similarity, similarity_naive, spans
from sim.cameras import GRIPPER, STATIC
from sim.machine import describe
from sim.defaults import DEFAULT_DATA

BEGIN, END = "<!-- policy.tools.bench_search: begin -->", "<!-- policy.tools.bench_search: end -->"
IMPLS = ("naive", "packed-full", "packed", "pruned-area", "pruned-spans", "pruned")
SHAPES = ((STATIC.height, STATIC.width), (GRIPPER.height, GRIPPER.width))  # (H, W) of the masks
TITLE = "# Performance\n\nSpeed figures, each section written by the command it names.\n"


def pin_one_core() -> str:
    """Pin this process to one CPU (where the OS allows); returns what was done."""
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    except (AttributeError, OSError):  # pragma: no cover - macOS, Windows
        return "not pinned (os.sched_setaffinity unavailable)"


def similarity_full_width(gb, ga, sb, sa, cg, cga, cs, csa, alpha: float) -> np.ndarray:
    """``similarity`` without the live word-range cut: AND + popcount over every word."""
    return similarity(gb, ga, sb, sa, cg, cga, cs, csa, alpha, cut=False)


def unpack(bits: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Packed uint64 rows -> bool masks (N, H, W)."""
    n = shape[0] * shape[1]
    return np.unpackbits(bits.view(np.uint8), axis=1, count=n).astype(bool).reshape(len(bits), *shape)


class CandidateSet:
    """The candidate frames of one task under one preset, tiled ``scale`` times (the packed arrays
    really are tiled; the naive search loops ``scale`` times over the boolean masks of one copy)."""

    def __init__(self, index, rows: np.ndarray, scale: int = 1) -> None:
        self.base, self.scale = np.asarray(rows), scale
        rows = np.tile(rows, scale)
        self.rows = rows
        self.sb = np.ascontiguousarray(index.static_bits[rows])
        self.sa = np.asarray(index.static_area[rows])
        self.gb = np.ascontiguousarray(index.gripper_bits[rows])
        self.ga = np.asarray(index.gripper_area[rows])
        self.ssp, self.gsp = spans(self.sb), spans(self.gb)  # computed once per candidate set, as the policy does
        self.order = AreaOrder(self.ga, self.sa)

    def bool_masks(self) -> tuple[np.ndarray, np.ndarray]:
        """Boolean (static, gripper) masks of one copy of the candidates."""
        n = len(self.base)
        return unpack(self.sb[:n], SHAPES[0]), unpack(self.gb[:n], SHAPES[1])

    def __len__(self) -> int:
        return len(self.rows)


def search_once(impl: str, cands: CandidateSet, q: dict, alpha: float, masks=None) -> tuple[int, float]:
    """(best candidate, seconds) of one search; ``masks``: ``cands.bool_masks()``, for the naive one."""
    if impl == "naive":
        st, gr = masks if masks is not None else cands.bool_masks()
        n = len(st)
        t0 = time.perf_counter()
        best, best_s = -1, -1.0
        for k in range(cands.scale):
            for i in range(n):
                s = similarity_naive(q["g"], q["s"], gr[i], st[i], alpha)
                if s > best_s:
                    best, best_s = k * n + i, s
        return best, time.perf_counter() - t0
    if impl.startswith("pruned"):
        sp = (None, None) if impl == "pruned-area" else (cands.gsp, cands.ssp)
        t0 = time.perf_counter()
        best, _ = best_match(q["gb"], q["ga"], q["sb"], q["sa"], cands.gb, cands.ga, cands.sb, cands.sa, alpha,
                             cand_gripper_spans=sp[0], cand_static_spans=sp[1],
                             order=cands.order if impl == "pruned" else None)
        return best, time.perf_counter() - t0
    fn = similarity if impl == "packed" else similarity_full_width
    t0 = time.perf_counter()
    sims = fn(q["gb"], q["ga"], q["sb"], q["sa"], cands.gb, cands.ga, cands.sb, cands.sa, alpha)
    best = int(np.argmax(sims))
    return best, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.bench_search", description=__doc__.split("\n\n")[0])
    ap.add_argument("--segmenter", default="hsv", help="whose mask index to search (default hsv)")
    ap.add_argument("--data", default=DEFAULT_DATA)
    ap.add_argument("--queries", type=int, default=300, help="queries per setting for the packed implementations")
    ap.add_argument("--naive-queries", type=int, default=20, help="queries per setting for the naive one")
    ap.add_argument("--scales", default="1,2,5,10",
                    help="data sizes for the growth table, in multiples of the data set")
    ap.add_argument("--alpha", type=float, default=0.9)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default="results/performance/search.json")
    ap.add_argument("--md", default="results/performance.md", help="file whose search section is (re)written")
    a = ap.parse_args(argv)
    try:
        scales = sorted({int(x) for x in a.scales.split(",") if x.strip()})
    except ValueError:
        ap.error(f"--scales must be comma-separated integers, got {a.scales!r}")
    if not scales or scales[0] < 1:
        ap.error(f"--scales must be integers >= 1, got {a.scales!r}")
    if a.queries < 1 or a.naive_queries < 1:
        ap.error(f"--queries and --naive-queries must be >= 1, got {a.queries}, {a.naive_queries}")
    command = " ".join(["python -m policy.tools.bench_search",
                        *(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))])

    from policy.config import PRESETS, SearchConfig
    from policy.runner import ensure_data
    from policy.index import build_index

    pinned = pin_one_core()
    ensure_data(Path(a.data), workers=min(2, os.cpu_count() or 1))
    index = build_index(a.data, a.segmenter, workers=1)
    settings = {"paper": PRESETS["paper"],
                "all": SearchConfig(fraction=1.0, stride=1, max_offset=10_000, min_remaining=0)}
    tasks = sorted({w.task for w in index.windows})
    rng = np.random.default_rng(a.seed)

    # queries: a random stored frame of a random window of a random task; candidates: that task's others
    def make_queries(n):
        out = []
        for _ in range(n):
            task = tasks[rng.integers(len(tasks))]
            wins = index.windows_for(task)
            w = index.windows[wins[rng.integers(len(wins))]]
            r = w.row + int(rng.integers(w.length))
            st, gr = index.static_bits[r], index.gripper_bits[r]
            out.append({"task": task, "row": r, "sb": np.asarray(st), "sa": int(index.static_area[r]),
                        "gb": np.asarray(gr), "ga": int(index.gripper_area[r])})
        return out

    queries = make_queries(a.queries)
    for q in queries:
        q["s"] = unpack(q["sb"][None], SHAPES[0])[0]
        q["g"] = unpack(q["gb"][None], SHAPES[1])[0]

    from policy.factory import make_policy

    policies = {name: make_policy("search", index=index, segmenter=None, search=cfg) for name, cfg in settings.items()}
    by_task: dict[str, list[int]] = {}
    for qi, q in enumerate(queries):
        by_task.setdefault(q["task"], []).append(qi)
    naive_ids = set(range(min(a.naive_queries, len(queries))))

    from tqdm import tqdm

    combos = [("paper", 1)] + [("all", k) for k in scales]
    rows, agree = [], {}
    t_start = time.perf_counter()
    bar = tqdm(total=len(combos) * len(by_task), desc="search benchmark", unit="task")
    for setting, scale in combos:
        times = {impl: {} for impl in IMPLS}
        bests = {impl: {} for impl in IMPLS}
        sizes = {}
        ok = True
        for task, qids in by_task.items():  # one task's candidates in memory at a time
            c = CandidateSet(index, policies[setting].candidates(task, None).rows, scale)
            masks = c.bool_masks() if naive_ids & set(qids) else None
            for impl in IMPLS:
                for qi in qids:
                    if impl == "naive" and qi not in naive_ids:
                        continue
                    bests[impl][qi], times[impl][qi] = search_once(impl, c, queries[qi], a.alpha, masks)
                    sizes[qi] = len(c)
            for qi in qids:  # the packed searches find a match as good as the naive one; pruned, packed's own
                ok &= (bests["pruned"][qi] == bests["packed"][qi] == bests["pruned-area"][qi]
                       == bests["pruned-spans"][qi])
                if qi in naive_ids:
                    ok &= all(_same_score(c, queries[qi], bests["naive"][qi], bests[impl][qi], a.alpha)
                              for impl in ("packed", "packed-full"))
            del c, masks
            bar.update(1)
        agree[f"{setting}x{scale}"] = bool(ok)
        shared = sorted(times["naive"])
        for impl in IMPLS:
            ms = np.array(list(times[impl].values())) * 1e3
            rows.append({"setting": setting, "scale": scale, "impl": impl, "queries": len(ms),
                         "candidates_mean": float(np.mean([sizes[q] for q in times[impl]])),
                         "p50_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
                         "mean_ms": float(ms.mean()),
                         # per query, naive time / this time, on the queries both answered
                         "speedup_vs_naive_median": float(np.median([times["naive"][q] / times[impl][q]
                                                                     for q in shared]))})
    bar.close()
    frames = index.rows
    payload = {"command": command, "machine": f"{describe()}, numpy {np.__version__}",
               "pinned": pinned, "load_at_start": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
               "index_frames": frames, "tasks": len(tasks), "alpha": a.alpha, "seed": a.seed,
               "rows": rows, "best_match_agrees": agree, "seconds": round(time.perf_counter() - t_start, 1)}
    write_results(payload, Path(a.json), Path(a.md), markdown, BEGIN, END)
    return 0


def add_output_args(ap, json_default: str) -> None:
    """A benchmark's --json, --md and --report-only arguments."""
    ap.add_argument("--json", default=json_default)
    ap.add_argument("--md", default="results/performance.md")
    ap.add_argument("--report-only", action="store_true",
                    help="measure nothing: write the section of --md again from --json (the numbers of its run)")


def report_only(ap, a, render, begin: str, end: str) -> int:
    """--report-only: the section of ``a.md`` written again from ``a.json``; a clear error if it cannot be read."""
    try:
        payload = json.loads(Path(a.json).read_text())
    except (OSError, ValueError) as e:
        ap.error(f"--report-only reads {a.json}: {e}")
    write_results(payload, Path(a.json), Path(a.md), render, begin, end)
    return 0


def write_results(payload: dict, json_path: Path, md_path: Path, render, begin: str, end: str) -> None:
    """A benchmark's JSON file, and its section (``render(payload, json_path)``) of ``md_path``."""
    from policy.tools.report import insert
    from sim.cache import atomic_write_text

    json_path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(json_path, json.dumps(payload, indent=2) + "\n")
    md = render(payload, json_path)
    insert(md_path, md, begin, end, title=TITLE)
    print(md)


def _same_score(c: CandidateSet, q: dict, i: int, j: int, alpha: float) -> bool:
    """Candidates ``i`` and ``j`` score the same against query ``q`` (ties may pick either)."""
    if i == j:
        return True
    st, gr = unpack(c.sb[[i, j]], SHAPES[0]), unpack(c.gb[[i, j]], SHAPES[1])
    si = similarity_naive(q["g"], q["s"], gr[0], st[0], alpha)
    sj = similarity_naive(q["g"], q["s"], gr[1], st[1], alpha)
    return abs(si - sj) < 1e-9


def markdown(p: dict, json_path: Path) -> str:
    rows = {(r["setting"], r["scale"], r["impl"]): r for r in p["rows"]}
    L = ["## Search", "",
         f"Command: `{p['command']}` "
         f"(raw numbers: [{json_path.name}]({json_path.as_posix().removeprefix('results/')}))  ",
         f"Machine: {p['machine']}; {p['pinned']}; load average at start {p['load_at_start']:.2f}. Index: "
         f"{p['index_frames']} frames of {p['tasks']} tasks (hsv masks, scenes A-C). One search = one live frame "
         "(both views) against every candidate frame of the task, best match taken.", "",
         "| candidates | frames per search (mean) | naive p50 / p95 ms | packed, all words p50 / p95 ms | "
         "packed, every candidate p50 / p95 ms | pruned by areas p50 / p95 ms | "
         "pruned by areas and spans p50 / p95 ms | "
         "pruned, nearest areas first (policy) p50 / p95 ms | speed-up of the policy's search vs naive |",
         "|---|---|---|---|---|---|---|---|---|"]
    keys = [("paper", 1)] + sorted({(s, k) for s, k, _ in rows if s == "all"}, key=lambda x: x[1])
    for s, k in keys:
        n, f, pk = rows[(s, k, "naive")], rows[(s, k, "packed-full")], rows[(s, k, "packed")]
        pr = rows.get((s, k, "pruned"), pk)
        pa = rows.get((s, k, "pruned-area"), pk)
        ps = rows.get((s, k, "pruned-spans"), pk)
        name = "paper (20 %, stride 4)" if s == "paper" else f"all frames x{k}"
        L.append(f"| {name} | {pk['candidates_mean']:.0f} | {n['p50_ms']:.2f} / {n['p95_ms']:.2f} | "
                 f"{f['p50_ms']:.3f} / {f['p95_ms']:.3f} | {pk['p50_ms']:.3f} / {pk['p95_ms']:.3f} | "
                 f"{pa['p50_ms']:.3f} / {pa['p95_ms']:.3f} | {ps['p50_ms']:.3f} / {ps['p95_ms']:.3f} | "
                 f"{pr['p50_ms']:.3f} / {pr['p95_ms']:.3f} | {pr['speedup_vs_naive_median']:.0f}x |")
    one = rows.get(("all", 1, "pruned"), rows[("all", 1, "packed")])
    ok = all(p["best_match_agrees"].values())
    L += ["", f"All frames of the default data set, the policy's search: **{one['p50_ms']:.3f} ms** p50 "
              f"(goal: at most 0.5 ms), {one['speedup_vs_naive_median']:.0f}x the naive one "
              "(goal: at least 10x), both measured in this run. Best matches agree with the naive search on every "
              f"shared query: {'yes' if ok else 'NO'}. The paper reports 1.4-1.9 ms per search on its subset "
              "(with file reads and segmentation inside). The pruned search's best match equals the exhaustive "
              "packed one on every query (part of the agreement above).",
          f"Queries: {p['rows'][-1]['queries']} per setting ({rows[('all', 1, 'naive')]['queries']} of them also for "
          "naive); speed-up: the median over those shared queries of naive time / packed time."]
    return "\n".join(L)


if __name__ == "__main__":
    sys.exit(main())
