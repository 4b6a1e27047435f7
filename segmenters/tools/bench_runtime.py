"""python -m segmenters.tools.bench_runtime: the learned segmenters on each CPU runtime, side by side.

    python -m segmenters.tools.bench_runtime [--segmenters fastsam,grounded] [--scenes A,B,C] [--n 80]

For each segmenter and runtime (torch; ONNX Runtime; OpenVINO at f32 and at bf16), one process on
one thread: the time of ``segment`` per image and view (the first query of an image, which runs
the network), and the masks of every object of interest on every benchmark render (the aimed
states of ``segmenters.tools.bench``, scenes A-C: no choice is made on D) compared with torch's:
mean and least IoU, and the share of masks equal pixel for pixel. A runtime is eligible when its
mean IoU with torch is at least 0.99 in both views. The default of a segmenter is the fastest
eligible runtime at f32 (bf16 depends on the CPU, so its masks would differ between machines), and
ONNX Runtime when it is within 5 % of that one.
Runs are interleaved per image (each runtime segments image i before any segments image i + 1), so
the machine's drift hits all alike.

Writes its section of results/performance.md (between its markers) and
results/performance/runtime.json.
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

from sim.machine import describe

CONFIGS = (("torch", "runtime=torch"), ("onnx", "runtime=onnx"), ("openvino f32", "runtime=openvino"),
           ("openvino bf16", "runtime=openvino:precision=bf16"))
MIN_IOU = 0.99
BEGIN, END = "<!-- segmenters.tools.bench_runtime: begin -->", "<!-- segmenters.tools.bench_runtime: end -->"


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = int((a | b).sum())
    return 1.0 if union == 0 else int((a & b).sum()) / union


def measure(name: str, renders, configs=CONFIGS, objects=None, log=print) -> dict:
    """Per runtime and view: ms per image (p50, p95), IoU with torch (mean, min), share of equal masks."""
    import torch

    from segmenters.base import Query
    from segmenters.registry import from_spec
    from sim.tasks import OBJECTS

    torch.set_num_threads(1)
    objects = tuple(objects or OBJECTS)
    segs = {label: from_spec(f"{name}:{opts}") for label, opts in configs}
    queries = {o: Query(o) for o in objects}
    out: dict = {}
    n = len(renders.aim)
    for view in ("static", "gripper"):
        images = getattr(renders, f"rgb_{view}")
        times = {label: [] for label in segs}
        masks = {label: [] for label in segs}
        for label, seg in segs.items():  # warm-up: exports, sessions, lazy loads
            seg.segment(images[0], view, queries[objects[0]])
        for i in range(n):
            first = str(renders.aim[i]) if str(renders.aim[i]) in queries else objects[0]
            order = [first] + [o for o in objects if o != first]
            for label, seg in segs.items():
                img = images[i]
                t0 = time.perf_counter()
                m0 = seg.segment(img, view, queries[order[0]])
                times[label].append(1000 * (time.perf_counter() - t0))
                masks[label].append([m0] + [seg.segment(img, view, queries[o]) for o in order[1:]])
            if log and (i + 1) % 40 == 0:
                log(f"  {name} {view}: {i + 1}/{n} images")
        ref = masks[configs[0][0]]
        for label in segs:
            ious = [iou(a, b) for ra, rb in zip(ref, masks[label]) for a, b in zip(ra, rb)]
            equal = [bool(np.array_equal(a, b)) for ra, rb in zip(ref, masks[label]) for a, b in zip(ra, rb)]
            t = np.asarray(times[label])
            out.setdefault(label, {})[view] = {
                "ms_p50": float(np.median(t)), "ms_p95": float(np.quantile(t, 0.95)), "images": n,
                "masks": len(ious), "iou_mean": float(np.mean(ious)), "iou_min": float(np.min(ious)),
                "equal_share": float(np.mean(equal))}
    for label, views in out.items():
        views["ms_both_p50"] = views["static"]["ms_p50"] + views["gripper"]["ms_p50"]
        views["eligible"] = all(views[v]["iou_mean"] >= MIN_IOU for v in ("static", "gripper"))
    return out


PREFERRED = "onnx"  # within TIE of the fastest, ONNX Runtime (one small dependency, used by both segmenters)
TIE = 0.05


def default_runtime(result: dict) -> str:
    """The runtime to make the default: the fastest eligible one at f32 (bf16 depends on the CPU: without
    AMX / AVX512-BF16 OpenVINO runs it at f32, so masks would differ between machines); ONNX Runtime when
    within 5 % of it."""
    ok = {label: v["ms_both_p50"] for label, v in result.items() if v["eligible"] and "bf16" not in label}
    if not ok:
        return "torch"
    best = min(ok, key=ok.get)
    if PREFERRED in ok and ok[PREFERRED] <= (1 + TIE) * ok[best]:
        return PREFERRED
    return best


def report(results: dict, meta: dict) -> str:
    lines = ["## Learned segmenters on CPU runtimes", "",
             f"Command: `{meta['command']}` (raw numbers: [runtime.json](performance/runtime.json))  ",
             f"Machine: {meta['machine']}; one process, one thread; load average at start {meta['load']:.2f}. "
             f"Renders: the aimed benchmark states of scenes {meta['scenes']} ({meta['images']} per view), "
             f"every object of interest queried on each; time = the first query of an image (it runs the network), "
             f"median and 95th percentile. IoU and equal masks: against the torch path's masks of the same queries. "
             f"Eligible: mean IoU with torch >= {MIN_IOU} in both views.", "",
             "| segmenter | runtime | static ms p50 / p95 | gripper ms p50 / p95 | both views ms | speed-up vs torch | "
             "IoU with torch: mean / min (static; gripper) | equal masks (static; gripper) | eligible |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, res in results.items():
        base = res["torch"]["ms_both_p50"]
        for label, v in res.items():
            s, g = v["static"], v["gripper"]
            lines.append(f"| {name} | {label} | {s['ms_p50']:.1f} / {s['ms_p95']:.1f} | "
                         f"{g['ms_p50']:.1f} / {g['ms_p95']:.1f} | "
                         f"{v['ms_both_p50']:.1f} | {base / v['ms_both_p50']:.2f}x | "
                         f"{s['iou_mean']:.4f} / {s['iou_min']:.3f}; "
                         f"{g['iou_mean']:.4f} / {g['iou_min']:.3f} | {100 * s['equal_share']:.1f} %; "
                         f"{100 * g['equal_share']:.1f} % | {'yes' if v['eligible'] else 'no'} |")
    lines.append("")
    for name, res in results.items():
        lines.append(f"- {name}: default runtime by the rule (fastest eligible at f32; ONNX Runtime within "
                     f"{100 * TIE:.0f} % of it): **{default_runtime(res)}**.")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog="python -m segmenters.tools.bench_runtime", description=__doc__.split("\n\n")[0])
    ap.add_argument("--segmenters", default="fastsam,grounded", help="comma-separated names (default: %(default)s)")
    ap.add_argument("--scenes", default="A,B,C",
                    help="render scenes (default: %(default)s; D is never used for a choice)")
    ap.add_argument("--n", type=int, default=80, help="renders per scene (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="render seed (default: %(default)s, the benchmark's)")
    ap.add_argument("--out", default="results/performance.md", help="report with the markers (default: %(default)s)")
    ap.add_argument("--json", default="results/performance/runtime.json", help="raw numbers (default: %(default)s)")
    ap.add_argument("--from-json", help="write the report from this raw-numbers file instead of measuring")
    args = ap.parse_args(argv)
    from sim.cache import atomic_write_text, insert_between_markers

    if args.from_json:
        try:
            kept = json.loads(Path(args.from_json).read_text())
            results, meta = kept["results"], kept["meta"]
        except (OSError, ValueError, KeyError) as e:
            ap.error(f"--from-json {args.from_json}: not a bench_runtime file ({e})")
        insert_between_markers(args.out, report(results, meta), BEGIN, END)
        print(report(results, meta))
        return 0
    from segmenters.registry import list_segmenters

    names = [s.strip() for s in args.segmenters.split(",") if s.strip()]
    bad = [s for s in names if s not in list_segmenters()]
    if bad or not names:
        ap.error(f"--segmenters: unknown {', '.join(bad) or '(none given)'}; "
                 f"choose from: {', '.join(list_segmenters())}")
    if args.n < 1:
        ap.error(f"--n must be >= 1, got {args.n}")
    from segmenters.tools.renders import load_renders
    from sim.scene_spec import list_scenes

    scenes = [s for s in args.scenes.split(",") if s]
    unknown = [s for s in scenes if s not in list_scenes()]
    if unknown or not scenes:
        ap.error(f"--scenes: unknown {', '.join(unknown) or '(none given)'}; choose from: {', '.join(list_scenes())}")
    load = os.getloadavg()[0]
    renders = load_renders(scenes, args.n, args.seed)
    results = {}
    for name in names:
        print(f"{name}: {len(renders.aim)} renders x {len(CONFIGS)} runtimes", file=sys.stderr)
        results[name] = measure(name, renders, log=lambda m: print(m, file=sys.stderr))
    meta = {"command": "python -m segmenters.tools.bench_runtime " + shlex.join(argv), "load": load,
            "machine": f"{describe()}, numpy {np.__version__}", "scenes": ",".join(scenes), "images": len(renders.aim)}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(args.json), json.dumps({"meta": meta, "results": results, "min_iou": MIN_IOU}, indent=1))
    insert_between_markers(args.out, report(results, meta), BEGIN, END)
    print(report(results, meta))
    return 0


if __name__ == "__main__":
    sys.exit(main())
