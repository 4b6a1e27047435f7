"""CPU inference runtimes for the learned segmenters: torch, ONNX Runtime or OpenVINO, on one thread.

Exported models are made once per (weights, runtime, input size) and cached under
``$SEARCH_POLICY_CACHE/exports/``; a half-written export never becomes visible (it is built in a
private folder and renamed into place). Sessions run on one intra-op thread, as torch does here
(``torch.set_num_threads(1)``): evaluation runs one process per core.

- ``onnx_session(path)``: an onnxruntime InferenceSession on the CPU, one thread;
- ``openvino_model(xml, precision)``: an OpenVINO compiled model on the CPU, one thread, latency
  hint; ``precision`` f32 (the default) or bf16 (faster on CPUs with AMX / AVX512-BF16, masks may differ);
- ``cached_export(name, make)``: the folder ``make(tmp)`` fills, built once.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Callable

RUNTIMES = ("torch", "onnx", "openvino")
PRECISIONS = ("f32", "bf16")
THREADS = 1
PACKAGES = {"onnx": ("onnxruntime", "onnx"), "openvino": ("openvino",)}
INSTALL = {"onnx": "pip install onnxruntime onnx onnxslim", "openvino": "pip install openvino"}


def check_runtime(runtime: str, owner: str) -> str:
    """``runtime`` if it is known and its packages are installed, else a ValueError naming what to do."""
    import importlib.util

    if runtime not in RUNTIMES:
        raise ValueError(f"{owner}: unknown runtime {runtime!r}; choose one of: {', '.join(RUNTIMES)}")
    missing = [m for m in PACKAGES.get(runtime, ()) if importlib.util.find_spec(m) is None]
    if missing:
        raise ValueError(f"{owner}: runtime={runtime} needs the package(s) {', '.join(missing)} "
                         f"({INSTALL[runtime]}), or choose runtime=torch")
    return runtime


def exports_dir() -> Path:
    from sim.cache import cache_dir

    return cache_dir() / "exports"


def cached_export(name: str, make: Callable[[Path], None]) -> Path:
    """The folder ``exports/<name>``, made by ``make(tmp_folder)`` the first time (atomically)."""
    folder = exports_dir() / name
    if folder.is_dir():
        return folder
    tmp = folder.with_name(f"{folder.name}.tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        make(tmp)
        try:
            os.replace(tmp, folder)
        except OSError:  # another process finished the same export first
            if not folder.is_dir():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return folder


def onnx_session(path: str | Path):
    """An onnxruntime session on the CPU with one intra-op and one inter-op thread."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = THREADS
    so.inter_op_num_threads = THREADS
    so.log_severity_level = 3
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def openvino_config(precision: str = "f32") -> dict:
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose one of: {', '.join(PRECISIONS)}")
    # No CPU pinning: OpenVINO pins its one inference thread to the first core by default, so every
    # process of a 2-worker index build or evaluation ran its network on core 0 (two processes: 48 ms
    # a call each, against 18 ms alone; unpinned, about alone's). Pinning changes no output.
    return {"PERFORMANCE_HINT": "LATENCY", "INFERENCE_NUM_THREADS": THREADS, "INFERENCE_PRECISION_HINT": precision,
            "ENABLE_CPU_PINNING": False}


def openvino_model(xml: str | Path, precision: str = "f32"):
    """An OpenVINO model compiled for the CPU: one thread, latency hint, ``precision`` (f32 or bf16)."""
    import openvino as ov

    core = ov.Core()
    return core.compile_model(core.read_model(str(xml)), "CPU", openvino_config(precision))


def runtime_options(default: str, prefix: str = "") -> tuple:
    """The ``runtime`` and ``precision`` options of a learned segmenter (``prefix`` starts the help)."""
    from segmenters.base import Option

    return (Option("runtime", str, default, f"{prefix}CPU inference runtime of the network: torch, onnx (ONNX Runtime) "
                                            "or openvino, on one thread; exports are made once and cached",
                   choices=RUNTIMES),
            Option("precision", str, "f32", "runtime=openvino only: f32, or bf16 (faster on CPUs with AMX / "
                                            "AVX512-BF16; masks may differ from torch's)", choices=PRECISIONS))
