"""Fine-tuning: it changes the encoder, pulls phrasings of a task together, and is seeded."""

from __future__ import annotations

import json

import numpy as np
import pytest

import lang.build as build
from lang.build import RouterSettings, get_router
from lang.encoders import load_encoder
from lang.finetune import FinetuneConfig, finetune, main
from lang.instructions import flatten
from tests.cli_helpers import exit_code

# Two pairs of tasks that raw MiniLM confuses (same words, different direction or colour).
TINY = {
    "push_red_block_left": ["push the red block to the left", "slide the red block left",
                            "nudge the red cube leftwards", "shove the red block over to the left"],
    "push_red_block_right": ["push the red block to the right", "slide the red block right",
                             "nudge the red cube rightwards", "shove the red block over to the right"],
    "turn_on_led": ["turn on the green led", "press the button to switch on the led",
                    "make the led light up", "switch the green light on"],
    "turn_off_led": ["turn off the green led", "press the button to switch off the led",
                     "make the led go dark", "switch the green light off"],
}
QUICK = FinetuneConfig(loss="batch_all_triplet", lr=1e-3, epochs=4, batch_size=8, seed=0)


def _separation(emb: np.ndarray, labels: list[str]) -> float:
    """Mean cosine within tasks minus mean cosine between tasks."""
    lab = np.array(labels)
    sim = emb @ emb.T
    same = lab[:, None] == lab[None, :]
    off = ~np.eye(len(lab), dtype=bool)
    return float(sim[same & off].mean() - sim[~same].mean())


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp("ft")
    info = finetune(TINY, out, encoder="minilm", config=QUICK)
    return out, info


def test_config_is_validated():
    with pytest.raises(ValueError, match="unknown loss 'triplet'; choose one of: batch_all_triplet"):
        FinetuneConfig(loss="triplet")
    with pytest.raises(ValueError, match="even number"):
        FinetuneConfig(batch_size=5)
    with pytest.raises(ValueError, match=r"unknown fine-tuning settings \['lr_max'\]"):
        FinetuneConfig.from_dict({"lr_max": 1.0})


@pytest.mark.slow
def test_finetune_changes_embeddings_and_pulls_tasks_together(tuned):
    out, info = tuned
    saved = json.loads((out / "finetune_info.json").read_text())
    assert saved == info and info["steps"] > 0 and info["n_phrasings"] == 16 and info["torch_threads"] == 1
    texts, labels = flatten(TINY)
    raw, ft = load_encoder("minilm").encode(texts), load_encoder(out).encode(texts)
    assert np.abs(raw - ft).max() > 0.05  # the model really moved
    np.testing.assert_allclose(np.linalg.norm(ft, axis=1), 1.0, atol=1e-5)
    assert _separation(ft, labels) > _separation(raw, labels) + 0.1
    # unseen phrasings of the trained tasks separate better too
    probes = ["push the red cube to the left", "move the red block left", "push the red cube to the right",
              "move the red block right", "switch the led on", "light up the led", "switch the led off",
              "put out the led"]
    plabels = [t for t in TINY for _ in range(2)]
    assert _separation(load_encoder(out).encode(probes), plabels) > _separation(
        load_encoder("minilm").encode(probes), plabels)


@pytest.mark.slow
def test_finetune_is_reproducible_under_a_seed(tuned, tmp_path):
    out, _ = tuned
    finetune(TINY, tmp_path / "again", encoder="minilm", config=QUICK)
    texts, _ = flatten(TINY)
    np.testing.assert_allclose(load_encoder(tmp_path / "again").encode(texts), load_encoder(out).encode(texts),
                               atol=1e-6)


@pytest.mark.slow
def test_finetuned_router_routes_and_caches_its_encoder(tmp_path):
    build._MEMO.clear()
    settings = RouterSettings(finetune=QUICK, gate_folds=2)
    router = get_router("minilm", finetune=True, instructions=TINY, settings=settings, cache_dir=tmp_path,
                        log=lambda m: None)
    folder = next((tmp_path / "lang" / "routers").iterdir())
    assert folder.name.startswith("minilm-ft-") and (folder / "encoder" / "finetune_info.json").is_file()
    assert router.info["finetuned"] and router.info["finetune"]["steps"] > 0
    texts, labels = flatten(TINY)
    assert [t for t, _ in router.route_batch(texts)] == labels
    # the gate scores in the fine-tuned encoder's space (one encoder pass per instruction), and unrelated
    # sentences stay unknown after fine-tuning
    assert router.gate_encoder_ref == router.encoder_ref == str((folder / "encoder").resolve())
    for probe in ("make me a sandwich", "what is the weather like today", "tell me a joke"):
        assert router.route(probe)[0] == "unknown", probe
    build._MEMO.clear()


def test_cli_reports_bad_encoder(tmp_path, capsys):
    assert exit_code(main, ["--out", str(tmp_path / "o"), "--encoder", str(tmp_path / "missing")]) == 2
    assert "no folder at" in capsys.readouterr().err
