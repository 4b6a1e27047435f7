"""Encoders load offline, give unit float32 vectors, and fail clearly on bad folders."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from lang.encoders import EncoderError, folder_fingerprint, load_encoder, resolve_encoder


@pytest.fixture(scope="module")
def minilm():
    return load_encoder("minilm")


def test_minilm_loads_offline_and_encodes_unit_vectors(minilm):
    assert os.environ["HF_HUB_OFFLINE"] == "1" and os.environ["TRANSFORMERS_OFFLINE"] == "1"
    assert minilm.dim == 384
    emb = minilm.encode(["open the drawer", "turn on the green led", "make me a sandwich"])
    assert emb.shape == (3, 384) and emb.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)
    # related instructions are closer than unrelated ones
    near = minilm.encode(["pull the drawer open"])[0]
    assert near @ emb[0] > near @ emb[1] and near @ emb[0] > near @ emb[2]


def test_encode_is_deterministic_and_handles_edge_cases(minilm):
    a = minilm.encode(["push the red block left"])
    np.testing.assert_array_equal(a, minilm.encode(["push the red block left"]))
    assert minilm.encode([]).shape == (0, 384)
    with pytest.raises(TypeError, match="list of strings"):
        minilm.encode("open the drawer")


def test_loading_from_a_folder_matches_the_registered_name(minilm, tmp_path):
    folder = tmp_path / "my-minilm"
    shutil.copytree(minilm.path, folder)
    enc = load_encoder(folder)
    assert enc.path == folder.resolve() and enc.name == "my-minilm"
    texts = ["close the drawer", "lift the pink block from the slider"]
    np.testing.assert_allclose(enc.encode(texts), minilm.encode(texts), atol=1e-6)
    assert enc.identity.split(":")[1] == minilm.identity.split(":")[1]  # same files, same fingerprint


def test_unknown_name_or_missing_folder(tmp_path):
    with pytest.raises(EncoderError, match=r"unknown encoder 'gte': not a registered name \(choose one of: minilm\)"):
        resolve_encoder("gte")
    missing = tmp_path / "no-such-model"
    with pytest.raises(EncoderError, match=f"no folder at {missing}"):
        load_encoder(missing)


def test_folder_that_is_not_a_model(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(EncoderError, match=f"{tmp_path} is not a sentence-transformers model"):
        load_encoder(tmp_path)
    with pytest.raises(EncoderError, match="is not a folder"):
        load_encoder(tmp_path / "notes.txt")


def test_folder_with_broken_model_files(tmp_path):
    (tmp_path / "config.json").write_text("{broken")
    with pytest.raises(EncoderError, match=f"could not load a sentence-transformers model from {tmp_path}"):
        load_encoder(tmp_path)


def test_fingerprint_changes_with_the_files(tmp_path):
    (tmp_path / "config.json").write_text('{"a": 1}')
    before = folder_fingerprint(tmp_path)
    assert folder_fingerprint(tmp_path) == before
    (tmp_path / "config.json").write_text('{"a": 2}')
    assert folder_fingerprint(tmp_path) != before


def test_the_onnx_runtime_gives_torch_embeddings(minilm, tmp_path, monkeypatch):
    """runtime="onnx" exports the transformer once into the cache and embeds as torch does."""
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path))
    fast = load_encoder("minilm", runtime="onnx")
    assert fast.runtime == "onnx" and list((tmp_path / "lang" / "onnx").glob("*.onnx"))
    texts = ["open the drawer", "could you please switch off the yellow lamp?", "x", "tunr teh light off " * 30]
    np.testing.assert_allclose(fast.encode(texts), minilm.encode(texts), atol=1e-5)
    assert fast.encode([]).shape == (0, 384)
    with pytest.raises(EncoderError, match="unknown encoder runtime 'tpu'; choose one of: torch, onnx"):
        load_encoder("minilm", runtime="tpu")


def test_the_int8_runtime_is_close_to_torch(minilm, tmp_path, monkeypatch):
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path))
    q = load_encoder("minilm", runtime="onnx-int8")
    assert q.runtime == "onnx-int8" and list((tmp_path / "lang" / "onnx").glob("*-int8pc.onnx"))
    texts = ["open the drawer", "could you please switch off the yellow lamp?", "lift the red block off the shelf"]
    cos = (q.encode(texts) * minilm.encode(texts)).sum(axis=1)
    assert cos.min() > 0.98  # 8-bit weights: close, not equal, so a router fits and routes with one runtime
