"""python -m policy.tools.bench_index: how long each segmenter's mask index takes to build from scratch.

Every search-policy run first needs the mask index of its segmenter: both views of every frame of
every annotated training window, segmented and packed (policy.index). This tool builds the full
index (every task, every training scene) of each ``--segmenters`` spec in a fresh, temporary
index folder, so nothing cached is reused, with ``--workers`` processes, and reports its wall time
against the goal (at most 20 minutes on 2 cores), its frames, its size on disk and the frames
segmented per second. The network exports (segmenters.runtimes) stay in the project cache: they
are made once per machine, not per index; a row says when its build made one (its time is then
inside the build's).

Writes a JSON file and its section of results/performance.md after each segmenter; a rerun on the
same machine, data set and workers keeps the rows already measured (so a killed run resumes with
the next segmenter; delete the JSON to measure all again). ``--report-only`` writes the section
again from the JSON, measuring nothing.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import tempfile
from pathlib import Path

from sim.machine import describe
from sim.defaults import DEFAULT_DATA

BEGIN, END = "<!-- policy.tools.bench_index: begin -->", "<!-- policy.tools.bench_index: end -->"
GOAL_SECONDS = 20 * 60.0


def measure(data: Path, spec: str, label: str, workers: int) -> dict:
    """Build ``spec``'s full index of ``data`` in a temporary folder; its figures."""
    from policy.index import build_index
    from segmenters.runtimes import exports_dir

    def exports() -> set[str]:
        return {p.name for p in exports_dir().glob("*")} if exports_dir().is_dir() else set()

    before = exports()
    with tempfile.TemporaryDirectory(prefix="bench-index-") as tmp:
        index = build_index(data, spec, workers=workers, cache=Path(tmp))
        build = index.meta["build"]
        if build["windows_built"] != index.meta["windows"]:  # a fresh folder: nothing may be reused
            raise RuntimeError(f"{spec}: built {build['windows_built']} of {index.meta['windows']} windows")
        row = {"segmenter": spec, "label": label, "windows": index.meta["windows"],
               "frames": index.rows, "seconds": build["seconds"], "workers": build["workers"],
               "bytes_on_disk": index.disk_bytes(),
               # a learned segmenter's runtime export is made once per machine; if this build made it,
               # its time is inside ``seconds``
               "exports_made": sorted(exports() - before)}
    row["frames_per_s"] = row["frames"] / row["seconds"] if row["seconds"] > 0 else None
    row["goal_met"] = row["seconds"] <= GOAL_SECONDS
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m policy.tools.bench_index", description=__doc__.split("\n\n")[0])
    ap.add_argument("--segmenters", default="hsv,oracle,fastsam,grounded", help="comma-separated segmenter specs")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="build processes (default 2)")
    ap.add_argument("--data", default=DEFAULT_DATA)
    from policy.tools.bench_search import add_output_args, report_only, write_results

    add_output_args(ap, "results/performance/index_build.json")
    a = ap.parse_args(argv)
    if a.report_only:
        return report_only(ap, a, markdown, BEGIN, END)
    if a.workers < 1:
        ap.error(f"--workers must be >= 1, got {a.workers}")
    from segmenters.registry import from_spec

    specs = [s.strip() for s in a.segmenters.split(",") if s.strip()]
    if not specs:
        ap.error("--segmenters is empty")
    try:
        labels = {s: from_spec(s).label() for s in specs}
    except (ValueError, FileNotFoundError) as e:
        ap.error(str(e))
    from policy.runner import ensure_data

    data = Path(a.data)
    ensure_data(data, workers=a.workers)
    command = " ".join(["python -m policy.tools.bench_index",
                        *(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))])
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    machine = describe()
    from policy.index import split_identity

    ident = split_identity(data / "training")
    kept = _resumable(Path(a.json), machine, ident, a.workers)
    payload = {"command": command, "machine": machine, "load_at_start": load0, "data": str(data),
               "data_identity": ident, "goal_seconds": GOAL_SECONDS, "rows": []}
    if kept is not None:  # an interrupted run of the same setting: keep its finished rows
        payload["load_at_start"] = kept["load_at_start"]
    done = {r["segmenter"]: r for r in (kept or {}).get("rows", [])}
    for s in specs:
        if s in done:
            print(f"{s}: kept from {a.json}", file=sys.stderr)
            payload["rows"].append(done[s])
        else:
            payload["rows"].append(measure(data, s, labels[s], a.workers))
        # each finished row is on disk at once: a killed run resumes with the next segmenter
        write_results(payload, Path(a.json), Path(a.md), markdown, BEGIN, END)
    return 0


def _resumable(json_path: Path, machine: str, ident: dict, workers: int) -> dict | None:
    """The earlier payload of ``json_path`` if it was measured on this machine, data and workers."""
    import json

    try:
        old = json.loads(json_path.read_text())
    except (OSError, ValueError):
        return None
    same = (old.get("machine") == machine and old.get("data_identity") == ident
            and all(r.get("workers") == workers for r in old.get("rows", [])))
    return old if same else None


def markdown(p: dict, json_path: Path) -> str:
    L = ["## Mask index build", "",
         f"Command: `{p['command']}` "
         f"(raw numbers: [{json_path.name}]({json_path.as_posix().removeprefix('results/')}))  ",
         f"Machine: {p['machine']}, load average at start {p['load_at_start']:.2f}. Data: `{p['data']}`, "
         "training split (every annotated window of the training scenes, both views of every frame). Each index "
         "is built from scratch in an empty folder. The learned segmenters' runtime exports are made once per "
         "machine; a row marked * made its own, and its time includes that.", "",
         "| segmenter | windows | frames | workers | build time | frames/s | on disk | goal (at most "
         f"{p['goal_seconds'] / 60:.0f} min) |", "|---|---|---|---|---|---|---|---|"]
    for r in p["rows"]:
        fps = f"{r['frames_per_s']:.1f}" if r["frames_per_s"] else "n/a"
        L.append(f"| {r['label']}{' *' if r.get('exports_made') else ''} | {r['windows']} | {r['frames']} | "
                 f"{r['workers']} | {r['seconds'] / 60:.1f} min "
                 f"({r['seconds']:.0f} s) | {fps} | {r['bytes_on_disk'] / 2**20:.1f} MiB | "
                 f"{'met' if r['goal_met'] else 'not met'} |")
    for r in p["rows"]:
        if not r["goal_met"]:
            L += ["", f"{r['label']}: {r['seconds'] / 60:.1f} min, {r['seconds'] / p['goal_seconds']:.1f}x the goal of "
                      f"{p['goal_seconds'] / 60:.0f} min: not met. At {r['frames_per_s']:.1f} frames/s on "
                      f"{r['workers']} "
                      f"workers, meeting it takes {r['frames'] / p['goal_seconds']:.1f} frames/s; the network's time "
                      "per view is in the runtime section above."]
    return "\n".join(L)


if __name__ == "__main__":
    import signal

    # a kill (SIGTERM, as `kill -- -PGID` sends) unwinds like Ctrl-C: the temporary index folder
    # (a full index is about 235 MiB) is removed and the rows already written stay
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    sys.exit(main())
