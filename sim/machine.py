"""What a benchmark ran on, in one line: ``x86_64 (AMD EPYC, family 26 model 2, AVX-512), 2 cores, Python 3.11.7``.

The CPU is part of it because figures measured on two machines are not comparable (the same
network runs twice as fast on one CPU as on another), and the machines this project runs on
change between sessions. The model name alone does not tell them apart: two hosts that both read
"AMD EPYC" were a Zen 5 with AVX-512 and an earlier core with AVX2 only, and numpy, OpenVINO and
onnxruntime pick other kernels on each (a demonstration data set rebuilt on the second came out
with other frames). So the line also names the CPU's family and model and its widest vector
instructions. Standard library only.

``Timers`` adds up the wall time of the calls it wraps, by bucket, for the benchmarks' breakdowns.
"""

from __future__ import annotations

import os
import platform
import time
from collections import defaultdict
from pathlib import Path


class Timers:
    """Wraps methods of live objects to add their wall time (and count their calls) to named buckets."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)

    def wrap(self, obj, name: str, bucket: str) -> None:
        fn = getattr(obj, name)

        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.seconds[bucket] += time.perf_counter() - t0
                self.calls[bucket] += 1

        setattr(obj, name, timed)


def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of /proc/cpuinfo (empty where there is none)."""
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if not line.strip():
                break
            key, _, value = line.partition(":")
            fields[key.strip()] = value.strip()
    except OSError:
        pass
    return fields


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo on Linux; platform.processor() elsewhere)."""
    return _cpuinfo().get("model name") or platform.processor() or "unknown CPU"


def vector_isa(flags: str | None = None) -> str | None:
    """The widest x86 vector instructions the CPU has: 'AVX-512', 'AVX2', 'AVX' or 'SSE'; None
    where the flags are unknown (not Linux, or not x86)."""
    flags = _cpuinfo().get("flags") if flags is None else flags
    if not flags:
        return None
    have = set(flags.split())
    for flag, name in (("avx512f", "AVX-512"), ("avx2", "AVX2"), ("avx", "AVX"), ("sse2", "SSE")):
        if flag in have:
            return name
    return None


def cpu() -> str:
    """The CPU in a few words: model name, family and model numbers, widest vector instructions."""
    info = _cpuinfo()
    parts = [cpu_model()]
    if info.get("cpu family") and info.get("model"):
        parts.append(f"family {info['cpu family']} model {info['model']}")
    isa = vector_isa(info.get("flags", ""))
    if isa:
        parts.append(isa)
    return ", ".join(parts)


def describe() -> str:
    return f"{platform.machine()} ({cpu()}), {os.cpu_count()} cores, Python {platform.python_version()}"
