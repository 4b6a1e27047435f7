"""The shipped instruction sets and the loader's validation."""

from __future__ import annotations

import json

import pytest

from lang.instructions import (
    MIN_TEST_PER_TASK,
    MIN_TRAIN_PER_TASK,
    TEST_PATH,
    TRAIN_PATH,
    InstructionSetError,
    check_disjoint,
    fingerprint,
    flatten,
    load_instructions,
    load_ood,
    load_test,
    load_train,
    normalize,
    validate,
)
from sim.tasks import TASKS


def test_shipped_sets_cover_exactly_the_34_tasks():
    train, test = load_train(), load_test()
    assert list(train) == list(TASKS)
    assert list(test) == list(TASKS)
    assert min(map(len, train.values())) >= MIN_TRAIN_PER_TASK == 10
    assert min(map(len, test.values())) >= MIN_TEST_PER_TASK == 3


def test_shipped_train_and_test_are_disjoint_after_normalisation():
    train, test = load_train(), load_test()
    check_disjoint(train, test)
    train_norm = {normalize(p) for ps in train.values() for p in ps}
    assert not train_norm & {normalize(p) for ps in test.values() for p in ps}


def test_shipped_files_are_plain_json_readable_without_lang():
    # sim.demos.collect reads these by path with nothing but json.
    for path in (TRAIN_PATH, TEST_PATH):
        data = json.loads(path.read_text())
        assert all(isinstance(k, str) and all(isinstance(p, str) for p in v) for k, v in data.items())
    ood = load_ood()
    assert len(ood) >= 10 and "make me a sandwich" in ood
    train_norm = {normalize(p) for ps in load_train().values() for p in ps}
    assert not train_norm & {normalize(s) for s in ood}


def test_block_tasks_name_their_colour_and_light_tasks_vary():
    train = load_train()
    for task, phrasings in train.items():
        for colour in ("red", "blue", "pink"):
            if f"_{colour}_" in task:
                assert all(colour in p for p in phrasings), task
    # lights, and block tasks that name no colour, are phrased both with and without colours
    checks = [("turn_on_lightbulb", ("yellow",)), ("turn_off_led", ("green",))]
    checks += [(t, ("red", "blue", "pink")) for t in ("place_in_slider", "place_in_drawer", "push_into_drawer",
                                                       "stack_block", "unstack_block")]
    for task, colours in checks:
        with_colour = [any(c in p.split() for c in colours) for p in train[task]]
        assert any(with_colour) and not all(with_colour), task


def test_normalize_collapses_case_and_whitespace():
    assert normalize("  Open  the\tDrawer ") == "open the drawer"


@pytest.mark.parametrize(
    "data, message",
    [
        ({}, "non-empty JSON object"),
        ([], "non-empty JSON object"),
        ({"open_drawer": "open the drawer"}, "expected a list"),
        ({"open_drawer": ["open the drawer", ""]}, "non-empty strings"),
        ({"open_drawer": ["open the drawer", 3]}, "non-empty strings"),
        ({"open_drawer": ["open the drawer", "Open  the drawer"]}, "appears twice"),
        ({"open_drawer": ["open the drawer"], "close_drawer": ["OPEN the drawer"]}, "also under task 'open_drawer'"),
    ],
)
def test_validate_rejects_malformed_sets(data, message):
    with pytest.raises(InstructionSetError, match=message):
        validate(data)


def test_validate_checks_counts_and_task_names():
    with pytest.raises(InstructionSetError, match=r"'open_drawer' has 1 phrasings; at least 2"):
        validate({"open_drawer": ["open the drawer"]}, min_per_task=2)
    with pytest.raises(InstructionSetError, match=r"missing: \['close_drawer'\], unknown: \['opne_drawer'\]"):
        validate({"opne_drawer": ["open it"]}, tasks=["close_drawer"])


def test_load_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.json"
    with pytest.raises(InstructionSetError, match="not found: .*nope.json"):
        load_instructions(missing)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InstructionSetError, match="bad.json: not valid JSON"):
        load_instructions(bad)
    few = tmp_path / "few.json"
    few.write_text(json.dumps({"open_drawer": ["open the drawer"]}))
    with pytest.raises(InstructionSetError, match="few.json: task 'open_drawer' has 1 phrasings; at least 10"):
        load_train(few)
    with pytest.raises(InstructionSetError, match="non-empty JSON list"):
        load_ood(few)


def test_check_disjoint_reports_overlap():
    with pytest.raises(InstructionSetError, match="1 test phrasings also appear in train"):
        check_disjoint({"a": ["Open the drawer"]}, {"a": ["open  the DRAWER", "pull it"]})


def test_flatten_and_fingerprint():
    data = {"a": ["x", "y"], "b": ["z"]}
    assert flatten(data) == (["x", "y", "z"], ["a", "a", "b"])
    assert fingerprint(data) == fingerprint({"a": ["x", "y"], "b": ["z"]})
    assert fingerprint(data) != fingerprint({"a": ["x", "y"], "b": ["w"]})


def test_the_independent_test_set_and_the_ood_sets_are_disjoint_from_each_other_and_from_train():
    from collections import Counter

    from lang.instructions import (OOD_HELDOUT_PATH, OOD_PATH, OOD_TRAIN_PATH, DEV_PATH,
                                   load_ood_kinds)

    train, test = load_train(), load_test()
    indep = load_instructions(DEV_PATH, min_per_task=3, tasks=TASKS)
    check_disjoint(train, indep)
    check_disjoint(test, indep)
    cal, cal_kinds = load_ood_kinds(OOD_TRAIN_PATH)
    held, held_kinds = load_ood_kinds(OOD_HELDOUT_PATH)
    probes = load_ood(OOD_PATH)
    assert len(cal) >= 200 and len(held) >= 200  # the gate's calibration, and its held-out false-accept rate
    assert len({k for k in cal_kinds}) >= 5 and min(Counter(held_kinds).values()) >= 20  # several kinds each
    norm = lambda xs: {normalize(x) for x in xs}  # noqa: E731
    sets = {"calibration": norm(cal), "held-out": norm(held), "probes": norm(probes),
            "in-domain": norm(p for d in (train, test, indep) for ps in d.values() for p in ps)}
    assert len(sets["calibration"]) == len(cal) and len(sets["held-out"]) == len(held)
    names = list(sets)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert not sets[a] & sets[b], (a, b, sorted(sets[a] & sets[b])[:3])
