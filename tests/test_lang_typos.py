"""Typing errors (lang.typos) and their repair (lang.spelling)."""

from __future__ import annotations

import hashlib
import json
import re

import pytest

from lang.spelling import Speller, SpellerSettings
from lang.typos import KINDS, NEIGHBOURS, corrupt, corrupted_set

SENTENCE = "could you open the drawer, please?"


def _words(s: str) -> list[str]:
    return re.findall(r"[A-Za-z]+", s)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [1, 2, 3])
def test_each_kind_makes_its_error_and_the_same_seed_the_same_sentence(kind, n):
    out = corrupt(SENTENCE, kind, n, seed=0)
    assert out != SENTENCE and out == corrupt(SENTENCE, kind, n, seed=0)
    assert any(corrupt(SENTENCE, kind, n, seed=s) != out for s in range(1, 6)), "the seed changes nothing"
    clean, typed = _words(SENTENCE), _words(out)
    if kind in ("swap", "neighbour"):  # same words and lengths, n of them (or fewer, a word twice) changed
        assert [len(w) for w in typed] == [len(w) for w in clean]
        assert 1 <= sum(a != b for a, b in zip(clean, typed)) <= n
    elif kind == "drop":
        assert sum(map(len, typed)) == sum(map(len, clean)) - n
    elif kind == "double":
        assert sum(map(len, typed)) == sum(map(len, clean)) + n
    elif kind == "join":
        assert len(typed) == len(clean) - n and "".join(typed) == "".join(clean)
    else:  # case and punctuation only: the letters stay, in order
        assert "".join(typed).lower() == "".join(clean).lower()


def test_a_neighbour_is_a_key_next_to_it():
    assert set(NEIGHBOURS["f"]) == set("rtdgcv") and "q" not in NEIGHBOURS["p"]
    assert all(c not in keys for c, keys in NEIGHBOURS.items())


def test_a_corrupted_set_keeps_its_tasks_and_order_and_bad_arguments_are_named():
    data = {"open_drawer": ["open the drawer", "pull the drawer out"], "turn_on_led": ["switch the led on"]}
    out = corrupted_set(data, "swap", 1, seed=3)
    assert list(out) == list(data) and [len(v) for v in out.values()] == [2, 1]
    # a sentence's corruption does not depend on the rest of the set
    assert out["turn_on_led"] == corrupted_set({"turn_on_led": ["switch the led on"]}, "swap", 1, seed=3)["turn_on_led"]
    with pytest.raises(ValueError, match="unknown typo kind 'typo'; choose one of: swap, drop"):
        corrupt("x", "typo", 1)
    with pytest.raises(ValueError, match=">= 0"):
        corrupt("x", "swap", -1)


def test_the_held_out_mistyped_sets_are_pinned():
    """The seed-0 corruption of test.json and dev_independent.json defines held-out sets: it must not
    change silently (a change makes new sets; say so in results/clustering.md)."""
    from lang.instructions import DEV_PATH, TEST_PATH, load_instructions

    h = hashlib.sha256()
    for path in (TEST_PATH, DEV_PATH):
        data = load_instructions(path)
        for kind in KINDS:
            for n in (1, 2, 3):
                h.update(json.dumps(corrupted_set(data, kind, n, seed=0), sort_keys=True).encode())
    assert h.hexdigest()[:16] == HELD_OUT_FINGERPRINT


HELD_OUT_FINGERPRINT = "71286b6c1aaf8f76"


def _speller(**kw) -> Speller:
    train = {"open_drawer": ["open the drawer", "pull the drawer open"],
             "turn_off_lightbulb": ["turn the light off", "switch off the yellow light"],
             "push_red_block_left": ["push the red block left", "push a block into the drawer"]}
    return Speller.from_instructions(train, SpellerSettings(**kw), english=frozenset({"sandwich", "make", "me"}))


def test_the_speller_repairs_each_kind_of_error_and_keeps_the_rest():
    s = _speller()
    assert s.correct("opne the drawre") == "open the drawer"      # swaps (a word of the same letters wins a tie)
    assert s.correct("tunr teh light off") == "turn the light off"
    assert s.correct("pushthe red block left") == "push the red block left"  # joined
    assert s.correct("pull the drwer oppen") == "pull the drawer open"       # dropped, doubled
    assert s.correct("turn the yelow light off") == "turn the yellow light off"
    assert s.correct("OPEN THE DRAWER!!") == "OPEN THE DRAWER!!"              # known words keep their case
    assert s.correct("make me a sandwich") == "make me a sandwich"            # English words stay
    assert s.correct("qzxv the drawer") == "qzxv the drawer"                  # nothing near: as typed
    assert s.correct("open the dr4wer, please?") == "open the dr4wer, please?"  # only letter runs are words


def test_the_speller_settings_switch_each_step_off():
    assert _speller(split_joined=False).correct("pushthe") == "pushthe"
    assert _speller(max_edits=(0, 0, 0)).correct("opne") == "opne"
    assert _speller(keep_english=False).correct("make") == "make"  # nothing within one edit of it
    with pytest.raises(ValueError, match="max_edits must be three integers"):
        SpellerSettings(max_edits=(1, 2))
    s = SpellerSettings(max_edits=(0, 1, 2), first_letter=False)
    assert SpellerSettings.from_dict(s.as_dict()) == s


def test_context_uses_the_train_word_pairs():
    train = {"lift_pink_block_table": ["lift the pink block", "pick up the pink block"],
             "lift_red_block_table": ["lift the red block"], "open_drawer": ["open the drawer"]}
    english = frozenset({"pin", "sandwich", "make", "me"})
    plain = Speller.from_instructions(train, SpellerSettings(context=False), english=english)
    ctx = Speller.from_instructions(train, SpellerSettings(context=True), english=english)
    assert plain.correct("lift the pin block") == "lift the pin block"  # an English word stays
    assert ctx.correct("lift the pin block") == "lift the pink block"  # ... unless a near word pairs with "block"
    assert ctx.correct("make me a sandwich") == "make me a sandwich"
    assert ctx.correct("lift the rd block, now!") == "lift the red block, now!"
    assert ctx.correct("OPEN THE DRAWER") == "OPEN THE DRAWER"


def test_in_vocabulary_context_repairs_a_typo_that_made_another_train_word():
    train = {"turn_off_lightbulb": ["turn off the light", "switch the lamp off"],
             "turn_on_lightbulb": ["turn on the light"],
             "open_drawer": ["open the drawer", "take it out of the drawer"]}
    ctx = Speller.from_instructions(train, SpellerSettings(context=True), english=frozenset())
    vocab_ctx = Speller.from_instructions(train, SpellerSettings(context=True, context_vocab=True),
                                          english=frozenset())
    assert ctx.correct("turn of the light") == "turn of the light"  # "of" is a train word: kept
    assert vocab_ctx.correct("turn of the light") == "turn off the light"  # but "turn of" is no train pair
    assert vocab_ctx.correct("lamp of!") == "lamp off!"
    assert vocab_ctx.correct("take it out of the drawer") == "take it out of the drawer"  # a train pair stays
    assert vocab_ctx.correct("turn no the light") == "turn on the light"  # two swapped letters
    # only a dropped or swapped letter: "it" is not read as "in" (a substitution)
    assert vocab_ctx.correct("switch it off") == "switch it off"
    s = SpellerSettings(context_vocab=True)
    assert SpellerSettings.from_dict(s.as_dict()) == s and "context_vocab" not in SpellerSettings().as_dict()
