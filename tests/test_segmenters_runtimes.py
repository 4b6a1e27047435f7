"""The learned segmenters on ONNX Runtime and OpenVINO: the same masks as the torch path, clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from segmenters.registry import from_spec
from segmenters.runtimes import cached_export, check_runtime
from segmenters.tools.bench_runtime import MIN_IOU, default_runtime, iou, main, measure, report
from tests.cli_helpers import exit_code


@pytest.fixture(scope="module")
def renders():
    from segmenters.tools.renders import load_renders

    return load_renders(["A", "C"], 2, 0)


@pytest.fixture(autouse=True)
def cache(tmp_path_factory, monkeypatch):
    # exports go to a private cache, made once for the module's tests
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path_factory.getbasetemp() / "runtime-cache"))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["grounded", "fastsam"])
def test_runtimes_give_the_torch_masks(name, renders):
    configs = (("torch", "runtime=torch"), ("onnx", "runtime=onnx"), ("openvino f32", "runtime=openvino"))
    out = measure(name, renders, configs, objects=["red_block", "drawer_handle", "led"], log=None)
    for label in ("onnx", "openvino f32"):
        for view in ("static", "gripper"):
            assert out[label][view]["iou_mean"] >= MIN_IOU, (label, view, out[label][view])
        assert out[label]["eligible"]
    assert out["torch"]["static"]["iou_min"] == 1.0 and out["onnx"]["static"]["masks"] == 4 * 3


def test_bad_runtime_options_are_refused_with_the_choices():
    with pytest.raises(ValueError, match="runtime='tensorrt'; choose one of: torch, onnx, openvino"):
        from_spec("grounded:runtime=tensorrt")
    with pytest.raises(ValueError,
                       match="precision=.bf16. must be one of f32, bf16, "
                             "and other than f32 only with runtime=openvino"):
        from_spec("grounded:runtime=onnx:precision=bf16")
    with pytest.raises(ValueError, match="applies to runtime=openvino only"):
        from_spec("fastsam:runtime=onnx:precision=bf16")
    with pytest.raises(ValueError, match="runs on the CPU; device=cuda needs runtime=torch"):
        from_spec("fastsam:runtime=onnx:device=cuda")
    with pytest.raises(ValueError, match="unknown runtime 'x'"):
        check_runtime("x", "test")


def test_a_failed_export_leaves_nothing_and_a_good_one_is_made_once(tmp_path):
    def broken(folder):
        (folder / "half.onnx").write_text("x")
        raise RuntimeError("export failed")

    with pytest.raises(RuntimeError, match="export failed"):
        cached_export("thing", broken)
    from segmenters.runtimes import exports_dir

    assert not (exports_dir() / "thing").exists() and not list(exports_dir().glob("thing*"))
    calls = []
    made = cached_export("thing", lambda f: calls.append((f / "model.onnx").write_text("ok")))
    assert (made / "model.onnx").read_text() == "ok"
    assert cached_export("thing", lambda f: calls.append(1)) == made and len(calls) == 1


def test_the_default_rule_and_the_report(tmp_path):
    def row(ms, ok=True):
        v = {"ms_p50": ms / 2, "ms_p95": ms, "images": 2, "masks": 18, "iou_mean": 1.0 if ok else 0.9,
             "iou_min": 1.0, "equal_share": 1.0}
        return {"static": v, "gripper": v, "ms_both_p50": ms, "eligible": ok}

    res = {"torch": row(100), "onnx": row(80), "openvino f32": row(78), "openvino bf16": row(40)}
    assert default_runtime(res) == "onnx"  # within 5 % of the fastest f32 one; bf16 never the default
    res["openvino f32"] = row(60)
    assert default_runtime(res) == "openvino f32"
    assert default_runtime({"torch": row(100), "onnx": row(50, ok=False)}) == "torch"
    assert iou(np.zeros((2, 2), bool), np.zeros((2, 2), bool)) == 1.0
    meta = {"command": "x", "machine": "m", "load": 0.5, "scenes": "A", "images": 2}
    text = report({"grounded": res}, meta)
    assert "| grounded | onnx | 40.0 / 80.0 |" in text and "1.25x" in text and "**openvino f32**" in text
    raw = tmp_path / "runtime.json"
    raw.write_text(json.dumps({"meta": meta, "results": {"grounded": res}}))
    out = tmp_path / "perf.md"
    out.write_text("# Performance\n")
    assert main(["--from-json", str(raw), "--out", str(out)]) == 0
    assert ("<!-- segmenters.tools.bench_runtime: begin -->" in out.read_text()
            and "| grounded | torch |" in out.read_text())
    assert exit_code(main, ["--segmenters", "nope"]) == 2
    assert exit_code(main, ["--from-json", str(tmp_path / "missing.json")]) == 2


def test_openvino_models_run_on_one_unpinned_thread(tmp_path):
    # OpenVINO pins its inference thread to the first core by default, which put every worker
    # process's network on the same core; the compiled model must say pinning is off
    torch = pytest.importorskip("torch")
    pytest.importorskip("openvino")
    from segmenters.runtimes import openvino_model

    net = torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3, padding=1), torch.nn.ReLU())
    torch.onnx.export(net, torch.zeros(1, 3, 16, 16), str(tmp_path / "m.onnx"), dynamo=False)
    model = openvino_model(tmp_path / "m.onnx")
    assert model.get_property("ENABLE_CPU_PINNING") is False
    assert int(model.get_property("INFERENCE_NUM_THREADS")) == 1
    x = np.random.default_rng(0).random((1, 3, 16, 16)).astype(np.float32)
    with torch.no_grad():
        want = net(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(model({0: x})[0], want, atol=1e-5)
