"""sim.specs: the one option grammar (NAME:KEY=VALUE,...) and boolean vocabulary of every spec."""

from __future__ import annotations

import pytest

from sim.specs import format_spec, parse_bool, parse_options, parse_spec


def test_a_spec_is_a_name_and_comma_separated_options():
    assert parse_spec("hsv") == ("hsv", {})
    assert parse_spec("ours:switch_margin=0.2,lost_search=false") == ("ours", {"switch_margin": "0.2",
                                                                             "lost_search": "false"})
    assert parse_spec(" fastsam : weights = sim_rand ") == ("fastsam", {"weights": "sim_rand"})
    # the spelling of earlier runs (':' between a segmenter's options) reads the same
    assert parse_spec("hsv:positional=false:params=x.json") == parse_spec("hsv:positional=false,params=x.json")
    # a bare value names the positional key: a shift's severity
    assert parse_spec("noise:1", "shift", positional="severity") == ("noise", {"severity": "1"})
    spec = format_spec("ours", {"lost_search": False, "switch_margin": 0.2})
    assert spec == "ours:lost_search=false,switch_margin=0.2"
    assert parse_spec(format_spec("ours", {"lost_search": False})) == ("ours", {"lost_search": "false"})


@pytest.mark.parametrize("text, message", [
    ("hsv:positional", "bad segmenter spec 'hsv:positional': expected NAME[:KEY=VALUE,...]"),
    (":x=1", "bad segmenter spec ':x=1': expected NAME"),
    ("hsv:a=1,a=2", "segmenter spec option a is given twice"),
])
def test_a_bad_spec_names_itself_and_the_grammar(text, message):
    with pytest.raises(ValueError) as e:
        parse_spec(text, "segmenter spec")
    assert message in str(e.value)


def test_one_boolean_vocabulary():
    assert parse_bool("true") is True and parse_bool("FALSE") is False and parse_bool(True) is True
    for old, value in (("1", True), ("0", False), ("yes", True), ("no", False)):  # earlier runs' spellings
        assert parse_bool(old) is value
    with pytest.raises(ValueError, match="positional='maybe' must be true or false"):
        parse_bool("maybe", "positional")
    assert parse_options("a=1, b=two") == {"a": "1", "b": "two"}


def test_every_spec_reader_uses_the_grammar():
    from policy.config import parse_search
    from segmenters.registry import from_spec
    from sim.shift_spec import load_shift

    assert parse_search("ours:lost_search=no").lost_search is False
    assert from_spec("hsv:positional=0").settings["positional"] is False
    assert load_shift("noise:severity=1").identity() == load_shift("noise:1").identity()
    with pytest.raises(ValueError, match="a shift takes severity"):
        load_shift("noise:level=1")
