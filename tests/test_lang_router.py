"""The K-Means router: fitting, routing, rejection, storage, caching and determinism.

Uses a tiny three-task instruction set and the raw MiniLM encoder, so every test takes seconds.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import lang.build as build
from lang.build import RouterSettings, get_router, router_dir
from lang.encoders import load_encoder
from lang.instructions import flatten
from lang.gate import InDomainGate
from lang.router import UNKNOWN, InstructionRouter, hungarian_mapping, nearest_centroid
from tests.lang_helpers import TINY

RAW = RouterSettings(finetune=None, gate_folds=2)


def _same_routes(a, b):
    """The same tasks, and confidences equal up to the runtimes' float rounding (torch or onnxruntime)."""
    assert [t for t, _ in a] == [t for t, _ in b]
    np.testing.assert_allclose([c for _, c in a], [c for _, c in b], atol=1e-5)


@pytest.fixture(scope="module")
def minilm():
    return load_encoder("minilm")


@pytest.fixture(autouse=True)
def _fresh_memo():
    build._MEMO.clear()
    yield
    build._MEMO.clear()


def test_hungarian_mapping_undoes_a_permutation():
    tasks = np.array([0, 0, 1, 1, 2, 2, 2])
    clusters = np.array([2, 2, 0, 0, 1, 1, 0])  # one point of task 2 in the wrong cluster
    np.testing.assert_array_equal(hungarian_mapping(clusters, tasks, 3), [1, 2, 0])


def test_nearest_centroid_confidence_is_cosine_to_the_centroid():
    cents = np.array([[1.0, 0.0], [0.0, 0.5]], dtype=np.float32)
    x = np.array([[0.8, 0.6], [0.0, 1.0]], dtype=np.float32)
    ids, conf = nearest_centroid(x, cents)
    assert ids.tolist() == [0, 1]
    np.testing.assert_allclose(conf, [0.8, 1.0], atol=1e-6)


def test_fit_routes_every_train_phrasing_to_its_task(minilm):
    texts, labels = flatten(TINY)
    router = InstructionRouter.fit(minilm.encode(texts), labels, encoder=minilm, seed=0)
    assert [t for t, _ in router.route_batch(texts)] == labels
    task, conf = router.route("pull open the drawer")
    assert task == "open_drawer" and 0.5 < conf <= 1.0


def test_fit_needs_enough_points_and_known_labels(minilm):
    emb = minilm.encode(["open the drawer", "close the drawer"])
    with pytest.raises(ValueError, match="k=3 needs at least 3 embeddings"):
        InstructionRouter.fit(emb, ["a", "b"], tasks=["a", "b", "c"])
    with pytest.raises(ValueError, match=r"labels \['z'\] are not among"):
        InstructionRouter.fit(emb, ["a", "z"], tasks=["a", "b"])


def test_get_router_calibrates_a_gate_that_rejects_unrelated_instructions(minilm, tmp_path):
    messages = []
    router = get_router(minilm, finetune=False, instructions=TINY, settings=RAW, cache_dir=tmp_path,
                        log=messages.append)
    assert any("building the raw minilm router" in m for m in messages)
    cal = router.info["gate_calibration"]
    from lang.instructions import OOD_TRAIN_PATH, load_ood

    assert (cal["threshold"] == router.threshold and cal["n_in_domain"] == 12
            and cal["n_ood"] == len(load_ood(OOD_TRAIN_PATH)))
    # the default rule accepts 15 % of ood_train (here in the raw encoder's space, the one that routes)
    assert cal["rule"] == "ood_rate" and abs(cal["ood_accepted"] - 0.15) < 0.01
    assert router.gate_encoder_ref == router.encoder_ref
    texts, labels = flatten(TINY)
    assert [t for t, _ in router.route_batch(texts)] == labels
    task, conf = router.route("make me a sandwich")
    assert task == UNKNOWN and conf < router.threshold
    assert router.route("what is the weather like today")[0] == UNKNOWN
    (detail,) = router.route_details(["make me a sandwich"])
    assert detail.task == UNKNOWN and detail.cluster_task in TINY  # the cluster is still reported


def test_cache_hit_loads_without_refitting(minilm, tmp_path, monkeypatch):
    first = get_router(minilm, finetune=False, instructions=TINY, settings=RAW, cache_dir=tmp_path, log=lambda m: None)
    folder = router_dir("minilm", minilm.identity, TINY, RAW, tmp_path)
    assert (folder / "router.json").is_file() and (folder / "centroids.npy").is_file()
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(".tmp-")]  # built atomically
    stamp = (folder / "router.json").stat().st_mtime_ns

    def no_refit(*args, **kwargs):
        raise AssertionError("the cached router was refitted")

    monkeypatch.setattr(build, "build_router", no_refit)
    monkeypatch.setattr(InstructionRouter, "fit", no_refit)
    build._MEMO.clear()
    messages = []
    second = get_router("minilm", finetune=False, instructions=TINY, settings=RAW, cache_dir=tmp_path,
                        log=messages.append)
    assert messages == [] and (folder / "router.json").stat().st_mtime_ns == stamp
    np.testing.assert_array_equal(second.centroids, first.centroids)
    assert second.threshold == first.threshold
    probes = ["open the drawer please", "make me a sandwich"]
    _same_routes(second.route_batch(probes), first.route_batch(probes))  # a loaded router embeds with onnxruntime
    assert get_router("minilm", finetune=False, instructions=TINY, settings=RAW, cache_dir=tmp_path) is second


def test_cache_key_changes_with_instructions_and_settings(minilm, tmp_path):
    base = router_dir("minilm", minilm.identity, TINY, RAW, tmp_path)
    changed = {**TINY, "open_drawer": [*TINY["open_drawer"], "open up the drawer"]}
    assert router_dir("minilm", minilm.identity, changed, RAW, tmp_path) != base
    assert router_dir("minilm", minilm.identity, TINY, RouterSettings(finetune=None, gate_folds=2, seed=1),
                      tmp_path) != base
    assert router_dir("minilm", "minilm:another-model", TINY, RAW, tmp_path) != base
    assert router_dir("minilm", minilm.identity, TINY, RouterSettings(gate_folds=2), tmp_path) != base
    assert router_dir("minilm", minilm.identity, TINY, RAW, tmp_path, ood_train=["play music"]) != base
    assert base.parent == tmp_path / "lang" / "routers" and base.name.startswith("minilm-raw-")
    # a changed set builds a second router next to the first
    get_router(minilm, finetune=False, instructions=TINY, settings=RAW, cache_dir=tmp_path, log=lambda m: None)
    get_router(minilm, finetune=False, instructions=changed, settings=RAW, cache_dir=tmp_path, log=lambda m: None)
    assert len(list((tmp_path / "lang" / "routers").iterdir())) == 2


def test_cache_dir_defaults_to_the_environment_variable(tmp_path, monkeypatch):
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "c"))
    assert build.default_cache_dir() == tmp_path / "c"
    monkeypatch.delenv("SEARCH_POLICY_CACHE")
    assert build.default_cache_dir().name == "search-policy"


def test_same_seed_same_router(minilm, tmp_path):
    a = get_router(minilm, finetune=False, instructions=TINY, settings=RAW, cache_dir=tmp_path / "a",
                   log=lambda m: None)
    b = get_router(minilm, finetune=False, instructions=TINY, settings=RAW, cache_dir=tmp_path / "b",
                   log=lambda m: None)
    np.testing.assert_array_equal(a.centroids, b.centroids)
    assert a.threshold == b.threshold and a.cluster_to_task.tolist() == b.cluster_to_task.tolist()
    probes = ["pull the drawer", "switch on the led", "lift the red cube", "play some music"]
    assert a.route_batch(probes) == b.route_batch(probes)


def test_save_load_round_trip(minilm, tmp_path):
    texts, labels = flatten(TINY)
    emb = minilm.encode(texts)
    router = InstructionRouter.fit(emb, labels, encoder_ref="minilm", gate=InDomainGate(emb, 0.5), encoder=minilm)
    router.save(tmp_path / "r")
    meta = json.loads((tmp_path / "r" / "router.json").read_text())
    assert meta["tasks"] == list(TINY) and meta["encoder_ref"] == "minilm" and meta["gate_threshold"] == 0.5
    loaded = InstructionRouter.load(tmp_path / "r")
    assert loaded.threshold == 0.5
    np.testing.assert_array_equal(loaded.gate.refs, emb)
    probes = [*texts, "make me a sandwich"]
    _same_routes(loaded.route_batch(probes), router.route_batch(probes))
    assert loaded.route("make me a sandwich")[0] == UNKNOWN
    with pytest.raises(FileNotFoundError, match="no router at"):
        InstructionRouter.load(tmp_path / "missing")


def test_without_a_gate_nothing_is_rejected(minilm):
    texts, labels = flatten(TINY)
    router = InstructionRouter.fit(minilm.encode(texts), labels, encoder=minilm)
    task, conf = router.route("make me a sandwich")
    assert task in TINY and router.threshold == float("-inf")


def test_settings_are_validated():
    with pytest.raises(ValueError, match="gate_folds"):
        RouterSettings(gate_folds=1)
    with pytest.raises(ValueError, match="n_init"):
        RouterSettings(n_init=0)


def test_a_router_with_a_speller_routes_typos_and_keeps_it_on_disk(minilm, tmp_path):
    """The speller built from the train phrasings repairs before both encoders; save / load keeps it."""
    router = get_router(minilm, finetune=False, instructions=TINY, settings=RAW, cache_dir=tmp_path,
                        log=lambda m: None)
    assert router.speller is not None and RAW.spelling is not None
    clean, typed = router.route_details(["open the drawer"])[0], router.route_details(["opne teh drawre"])[0]
    assert typed.text == "open the drawer" and (typed.task, typed.confidence) == (clean.task, clean.confidence)
    meta = json.loads(next(tmp_path.rglob("router.json")).read_text())
    assert meta["spelling"]["settings"] == RAW.spelling.as_dict() and "drawer" in meta["spelling"]["vocabulary"]
    build._MEMO.clear()
    plain = get_router(minilm, finetune=False, instructions=TINY, settings=replace(RAW, spelling=None),
                       cache_dir=tmp_path, log=lambda m: None)
    assert plain.speller is None and plain.route_details(["opne teh drawre"])[0].text == "opne teh drawre"
    with pytest.raises(ValueError, match="unknown gate_calibration 'both'; choose one of: clean, typed"):
        RouterSettings(gate_calibration="both")


def test_the_typed_gate_calibration_scores_mistyped_train_phrasings_too(minilm, tmp_path):
    clean = get_router(minilm, finetune=False, instructions=TINY, settings=RAW, cache_dir=tmp_path,
                       log=lambda m: None)
    typed = get_router(minilm, finetune=False, instructions=TINY, settings=replace(RAW, gate_calibration="typed"),
                       cache_dir=tmp_path, log=lambda m: None)
    n = sum(map(len, TINY.values()))
    assert clean.info["gate_calibration"]["n_in_domain"] == n
    assert typed.info["gate_calibration"]["n_in_domain"] == n * 13  # clean + 6 kinds x 1 and 2 errors
    assert typed.threshold <= clean.threshold


@pytest.mark.slow
def test_the_shipped_router_routes_the_issues_typos(tmp_path):
    """The examples of issue 61, through the shipped (fine-tuned) router: about 1.5 min to build."""
    router = get_router(cache_dir=tmp_path, log=lambda m: None)
    assert router.route("opne the drawre")[0] == "open_drawer"
    assert router.route("tunr teh light off")[0] == "turn_off_lightbulb"
    assert router.route("OPEN THE DRAWER")[0] == "open_drawer"
    assert router.route("make me a sandwich")[0] == UNKNOWN


def test_the_no_false_reject_rule_keeps_every_in_domain_calibration_phrasing(minilm, tmp_path):
    router = get_router(minilm, finetune=False, instructions=TINY, settings=replace(RAW, gate_rule="no_false_reject"),
                        cache_dir=tmp_path)
    cal = router.info["gate_calibration"]
    assert (cal["rule"] == "no_false_reject" and cal["in_domain_rejected"] == 0.0
            and router.threshold < cal["in_domain_min"])
    assert router.route("make me a sandwich")[0] == UNKNOWN


def test_bad_gate_space_and_rate_are_named():
    with pytest.raises(ValueError, match="unknown gate_space 'both'; choose one of: routing, base"):
        RouterSettings(gate_space="both")
    with pytest.raises(ValueError, match="gate_ood_rate must be between 0 and 1, got 1.5"):
        RouterSettings(gate_ood_rate=1.5)


def test_a_loaded_router_repairs_with_the_same_word_pairs_as_the_built_one(minilm, tmp_path):
    """The speller's context (the train phrasings' word pairs) is saved with the router: a router read
    back from its folder repairs as the one just built (it once came back without them)."""
    from lang.router import InstructionRouter

    build._MEMO.clear()
    built = get_router(minilm, finetune=False, instructions=TINY, settings=RAW, cache_dir=tmp_path)
    folder = next((tmp_path / "lang" / "routers").iterdir())
    loaded = InstructionRouter.load(folder)
    assert built.speller.pairs and loaded.speller.pairs == built.speller.pairs
    for text in ("opne the drawre", "tunr teh light off", "pin block"):
        assert loaded.speller.correct(text) == built.speller.correct(text)
    build._MEMO.clear()
