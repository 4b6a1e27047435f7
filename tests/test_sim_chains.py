"""Chains of the long-horizon protocol: preconditions and effects, valid and deterministic chains,
coverage of the 34 tasks, states without a chain skipped, clear errors. Pure Python, no physics."""

from __future__ import annotations

import itertools
from collections import Counter
from types import SimpleNamespace

import numpy as np
import pytest

from sim import chains as C
from sim.demos import experts
from sim import state as S
from sim.scene_spec import load_scene
from sim.start_states import SYMBOLIC_STATES
from sim.tasks import BLOCK_COLORS, TASKS, task_category


def _st(slider="right", drawer="closed", led=0, bulb=0, red="table", blue="slider_left", pink="slider_right"):
    return C.ChainState(led, bulb, slider, drawer, (("red", red), ("blue", blue), ("pink", pink)))


@pytest.fixture(scope="module")
def thousand():
    return C.chains(1000)


def test_initial_symbolic_matches_start_states():
    for i in (0, 17, 191):
        s, st = C.initial_symbolic(i), SYMBOLIC_STATES[i]
        assert s.name == st.name and s.grasped is None
        assert C.initial_symbolic(st.name) == s and C.state_index(st.name) == i
    assert len({C.initial_symbolic(i) for i in range(192)}) == 192  # hashable, all different


def test_reachable_compartment_follows_our_slider_geometry():
    """The compartment experts._compartment_free calls free (door not in front of it) in every scene."""
    empty = {c: set() for c in BLOCK_COLORS}
    for name in ("A", "B", "C", "D"):
        scene = load_scene(name)
        for slider, q in (("right", 0.0), ("left", scene.slider_range)):
            obs = np.zeros(S.SCENE_OBS_DIM)
            obs[S.SLIDER] = q
            world, state = SimpleNamespace(scene=scene), SimpleNamespace(scene_obs=obs, contacts=empty)
            free = {f"slider_{side}" for side in ("left", "right") if experts._compartment_free(world, side, state)}
            assert free == {C.reachable_compartment(slider)}, (name, slider)


def test_block_tasks_need_the_block_on_the_table_and_a_free_hand():
    s = _st()
    for task in ("rotate_red_block_left", "push_red_block_right", "lift_red_block_table"):
        assert C.precondition_holds(task, s)
    assert C.apply("rotate_red_block_left", s) == s
    assert not C.precondition_holds("rotate_blue_block_left", s)  # blue is in the shelf
    held = C.apply("lift_red_block_table", s)
    assert held.grasped == "red" and held.place("red") == "grasped"
    for task in ("rotate_red_block_left", "move_slider_left", "open_drawer", "turn_on_led", "lift_blue_block_slider"):
        assert not C.precondition_holds(task, held), task


def test_slider_lift_and_place_use_the_reachable_compartment():
    s = _st(slider="right")  # door over the right compartment: blue (left) reachable, pink (right) not
    assert C.precondition_holds("lift_blue_block_slider", s)
    assert not C.precondition_holds("lift_pink_block_slider", s)
    assert not C.precondition_holds("move_slider_right", s)
    moved = C.apply("move_slider_left", s)
    assert moved.slider == "left"
    assert C.precondition_holds("lift_pink_block_slider", moved)
    assert not C.precondition_holds("lift_blue_block_slider", moved)
    # placing: the reachable compartment must be empty
    assert not C.precondition_holds("place_in_slider", _st(slider="right", red="grasped"))  # blue sits there
    assert not C.precondition_holds("place_in_slider", _st(slider="left", red="grasped"))  # pink sits there
    after = C.apply("place_in_slider", _st(slider="left", red="grasped", pink="table"))
    assert after.place("red") == "slider_right" and after.grasped is None
    assert not C.precondition_holds("place_in_slider", s)  # nothing held


def test_drawer_lights_and_drawer_blocks():
    s = _st()
    assert not C.precondition_holds("close_drawer", s)
    opened = C.apply("open_drawer", s)
    assert opened.drawer == "open" and C.apply("close_drawer", opened).drawer == "closed"
    on = C.apply("turn_on_led", C.apply("turn_on_lightbulb", s))
    assert (on.led, on.lightbulb) == (1, 1)
    assert not C.precondition_holds("turn_on_led", on) and C.precondition_holds("turn_off_lightbulb", on)
    assert not C.precondition_holds("place_in_drawer", _st(red="grasped"))  # drawer closed
    inside = C.apply("place_in_drawer", _st(drawer="open", red="grasped"))
    assert inside.place("red") == "drawer"
    assert C.precondition_holds("lift_red_block_drawer", inside)
    assert not C.precondition_holds("lift_red_block_drawer", C.apply("close_drawer", inside))
    pushed = C.apply("push_into_drawer", _st(drawer="open"))
    assert pushed.place("red") == "drawer"
    assert not C.precondition_holds("push_into_drawer", s)  # drawer closed


def test_stack_unstack_and_ambiguous_outcomes():
    s = _st(red="grasped", blue="table", pink="slider_left")
    stacked = C.apply("stack_block", s)
    assert stacked.place("red") == "stacked_top" and stacked.place("blue") == "stacked_bottom"
    assert stacked.grasped is None
    assert not C.precondition_holds("rotate_blue_block_left", stacked)
    assert C.apply("unstack_block", stacked).on("table") == ("red", "blue")
    assert not C.precondition_holds("unstack_block", _st())
    assert not C.precondition_holds("stack_block", _st())  # nothing held
    # two blocks on the table: a choice of block; apply takes red/blue/pink order, chains avoid it
    two = _st(drawer="open", blue="table")
    assert len(C.outcomes("push_into_drawer", two)) == 2
    assert C.apply("push_into_drawer", two).place("red") == "drawer"
    assert not C.is_valid_chain(two, ["push_into_drawer"])
    assert C.is_valid_chain(_st(drawer="open"), ["push_into_drawer"])
    two_bases = _st(red="grasped", blue="table", pink="table")
    assert len(C.outcomes("stack_block", two_bases)) == 2
    assert C.apply("stack_block", two_bases).place("blue") == "stacked_bottom"


def test_every_chain_is_valid(thousand):
    assert [c.index for c in thousand] == list(range(1000))
    for c in thousand:
        assert len(c.tasks) == 5 and len(set(c.tasks)) == 5
        assert len({task_category(t) for t in c.tasks}) == 5
        assert c.state_name == SYMBOLIC_STATES[c.state_index].name
        s = C.initial_symbolic(c.state_index)
        for t in c.tasks:
            assert C.precondition_holds(t, s), (c, t)
            assert len(C.outcomes(t, s)) == 1, (c, t)
            s = C.apply(t, s)
        assert C.is_valid_chain(c.state_index, c.tasks)


def test_chains_spread_over_all_states(thousand):
    per_state = Counter(c.state_index for c in thousand)
    assert len(per_state) == 192 and set(per_state.values()) == {5, 6}


def test_determinism_and_prefix(thousand):
    fifty = C.chains(50)
    assert fifty == C.chains(50) == thousand[:50]
    assert C.chains(10) == fifty[:10]
    other = C.chains(50, seed=1)
    assert other != fifty and all(C.is_valid_chain(c.state_index, c.tasks) for c in other)
    assert C.sample_chain(17) == C.sample_chain(17) == C.sample_chain(SYMBOLIC_STATES[17].name)
    assert C.first_tasks(10) == [(c.state_index, c.tasks[0]) for c in fifty[:10]]


def test_all_34_tasks_appear(thousand):
    seen = Counter(t for c in thousand for t in c.tasks)
    assert set(seen) == set(TASKS), sorted(set(TASKS) - set(seen))


def test_first_tasks_cover_every_category_a_start_state_allows(thousand):
    first = Counter(task_category(c.tasks[0]) for c in thousand)
    print("first tasks per category:", dict(first), "distinct first tasks:", len({c.tasks[0] for c in thousand}))
    # no start state has a block in the drawer, a held block or a stack: those can never come first
    never = {"lift_drawer", "place", "stack", "unstack"}
    assert not any(C.precondition_holds(t, C.initial_symbolic(i)) for i in range(192) for t in TASKS
                   if task_category(t) in never)
    assert set(first) == set(C.CATEGORIES) - never
    assert len({c.tasks[0] for c in thousand}) == 34 - 7  # all but lift_*_drawer, place_*, stack, unstack


def test_counts_match_brute_force_and_sampling_is_uniform():
    for i in (0, 100):
        brute = sum(C.is_valid_chain(i, seq) for seq in itertools.permutations(TASKS, 2))
        assert C.count_chains(i, 2) == brute > 0
    rng = np.random.default_rng(0)
    draws = Counter(C.sample_chain(5, 2, rng) for _ in range(3000))
    assert len(draws) == C.count_chains(5, 2)
    expected = 3000 / len(draws)
    assert min(draws.values()) > expected / 3 and max(draws.values()) < expected * 3


def test_states_without_a_chain_are_skipped():
    ok = C.feasible_states(11)  # a chain through all 11 categories exists from only some states
    assert 0 < len(ok) < 192
    bad = next(i for i in range(192) if i not in ok)
    assert C.count_chains(bad, 11) == 0
    with pytest.raises(ValueError, match=SYMBOLIC_STATES[bad].name):
        C.sample_chain(bad, 11)
    long = C.chains(2 * len(ok), length=11)
    assert Counter(c.state_index for c in long) == {i: 2 for i in ok}
    assert all(C.is_valid_chain(c.state_index, c.tasks) and len(c.tasks) == 11 for c in long)
    assert C.feasible_states(5) == tuple(range(192))


def test_bad_input_is_a_clear_error():
    s = _st()
    for fn in (C.precondition_holds, C.apply, C.outcomes):
        with pytest.raises(ValueError, match="fly_away.*open_drawer"):
            fn("fly_away", s)
    with pytest.raises(ValueError, match="precondition of 'close_drawer'"):
        C.apply("close_drawer", s)
    for key in (192, -1, "no_such_state"):
        with pytest.raises(ValueError, match=str(key)):
            C.initial_symbolic(key)
    for length in (0, 12, 2.5, True):
        with pytest.raises(ValueError, match=f"length {length!r}"):
            C.sample_chain(0, length)
        with pytest.raises(ValueError, match=f"length {length!r}"):
            C.chains(3, length=length)
    with pytest.raises(ValueError, match="n must .* -1"):
        C.chains(-1)
    with pytest.raises(ValueError, match="shelf"):
        _st(red="shelf")
    with pytest.raises(TypeError, match="ChainState"):
        C.precondition_holds("open_drawer", 0)
    assert C.chains(0) == []


def test_cli_prints_chains(capsys):
    C.main(["--n", "3"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 3 and lines[0].startswith("0\t")
    C.main(["--n", "20", "--stats"])
    assert "distinct first tasks" in capsys.readouterr().out
