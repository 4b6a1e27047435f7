"""CALVIN's long-horizon protocol: chains of five tasks sampled from the 192 symbolic start states.

A chain is a sequence of tasks from pairwise different categories (``sim.tasks.task_category``)
such that each task's precondition holds in the symbolic world state left by the tasks before it
(CALVIN's ``calvin_models/.../multistep_sequences.py``, re-written here on our own terms).

The symbolic world (``ChainState``): LED and lightbulb 0/1, slider "left"/"right", drawer
"open"/"closed", each block in one of ``PLACES``; the robot holds a block when one is "grasped".

Which shelf compartment can be reached depends on the sliding door. In our sim the slider joint
q is 0 for "right" and ``scene.slider_range`` (0.24 to 0.304 in A-D) for "left"
(``sim.start_states.symbolic_scene_obs``); the door's centre is at ``slider_x + 0.17 - q``
(``sim.desk``, ``sim.demos.experts._compartment_free``) and the compartments' centres at
``slider_x - 0.14`` and ``slider_x + 0.17`` (``SceneSpec.slider_compartments``). So with the
slider "right" the door covers the right compartment and the left one is open; with the slider
"left" it covers the left one and the right one is open: ``reachable_compartment``. That is
CALVIN's convention for lift_X_block_slider; we use it for place_in_slider too (CALVIN's own
place_in_slider table puts the block in "slider_right" when the slider is "right", which does not
agree with its lift table), and place_in_slider needs the reachable compartment to be empty.

Ambiguous outcomes: push_into_drawer with two blocks on the table, or stack_block with two
possible bases, has more than one outcome (the policy chooses the block). ``precondition_holds``
is true for them and ``apply`` takes the first block in red/blue/pink order, but a chain never
holds such a step: as in CALVIN (whose chain check wants exactly one next state), every step of a
chain has exactly one outcome, so the symbolic state along a chain is the one the scene will be in.

Sampling: ``sample_chain`` draws uniformly among all valid chains of a start state, which is the
distribution of CALVIN's rejection sampling (draw distinct tasks at random, keep the draw if it is
a valid chain) without the retries: the number of valid completions of every prefix is counted
(memoised) and each step is drawn in proportion. ``chains(n, length, seed)`` spreads n chains over
the start states that admit a chain (all 192 for length 5) in a seeded shuffled order, chain k on
state ``order[k % len(order)]`` with a generator seeded by (seed, state index, k), so the list for
a smaller n is a prefix of the list for a larger one. The single-instruction protocol from the
neutral pose (the paper's setting 2) uses the first task of each chain: ``first_tasks``.

``python -m sim.chains --n 10`` prints chains; ``--stats`` adds counts over them.
"""

from __future__ import annotations

import argparse
import functools
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np

from sim.start_states import SYMBOLIC_STATES, symbolic_state
from sim.tasks import BLOCK_COLORS, TASKS, check_task, task_block, task_category

PLACES: tuple[str, ...] = ("table", "slider_left", "slider_right", "drawer", "grasped", "stacked_top",
                           "stacked_bottom")
CATEGORIES: tuple[str, ...] = tuple(dict.fromkeys(task_category(t) for t in TASKS))  # 11, in TASKS order
_CATEGORY_BIT = {c: 1 << i for i, c in enumerate(CATEGORIES)}
_TASK_BITS: tuple[tuple[str, int], ...] = tuple((t, _CATEGORY_BIT[task_category(t)]) for t in TASKS)


@dataclass(frozen=True)
class ChainState:
    """The symbolic world a chain runs in (hashable). ``blocks`` is ((colour, place), ...) in
    red/blue/pink order."""

    led: int
    lightbulb: int
    slider: str  # "left" | "right"
    drawer: str  # "open" | "closed"
    blocks: tuple[tuple[str, str], ...]

    def __post_init__(self):
        if self.led not in (0, 1) or self.lightbulb not in (0, 1):
            raise ValueError(f"led and lightbulb must be 0 or 1, got {self.led!r} and {self.lightbulb!r}")
        if self.slider not in ("left", "right"):
            raise ValueError(f"slider must be 'left' or 'right', got {self.slider!r}")
        if self.drawer not in ("open", "closed"):
            raise ValueError(f"drawer must be 'open' or 'closed', got {self.drawer!r}")
        if tuple(c for c, _ in self.blocks) != BLOCK_COLORS:
            raise ValueError(f"blocks must name {', '.join(BLOCK_COLORS)} in that order, got {self.blocks!r}")
        bad = [p for _, p in self.blocks if p not in PLACES]
        if bad:
            raise ValueError(f"unknown block place(s) {bad}; choose from: {', '.join(PLACES)}")
        places = [p for _, p in self.blocks]
        if places.count("grasped") > 1 or places.count("stacked_top") != places.count("stacked_bottom") \
                or places.count("stacked_top") > 1:
            raise ValueError(f"impossible block places {places}: at most one grasped block and one stack")

    def place(self, color: str) -> str:
        for c, p in self.blocks:
            if c == color:
                return p
        raise ValueError(f"unknown block colour {color!r}; choose one of: {', '.join(BLOCK_COLORS)}")

    @property
    def grasped(self) -> str | None:
        """The colour of the block the robot holds, or None."""
        return next((c for c, p in self.blocks if p == "grasped"), None)

    def on(self, place: str) -> tuple[str, ...]:
        """The colours of the blocks in ``place`` (red/blue/pink order)."""
        return tuple(c for c, p in self.blocks if p == place)

    def moved(self, **places: str) -> ChainState:
        """A copy with the named blocks (colour=place) moved."""
        return replace(self, blocks=tuple((c, places.get(c, p)) for c, p in self.blocks))

    @property
    def name(self) -> str:
        blocks = "-".join(f"{c}_{p}" for c, p in self.blocks)
        return f"led{self.led}-bulb{self.lightbulb}-slider_{self.slider}-drawer_{self.drawer}-{blocks}"


def initial_symbolic(state_key: int | str) -> ChainState:
    """The ChainState of a symbolic start state (index 0..191 or name; nothing grasped)."""
    st = symbolic_state(state_key)
    return ChainState(st.led, st.lightbulb, st.slider, st.drawer, tuple(st.blocks))


def state_index(state_key: int | str) -> int:
    """The index 0..191 of a symbolic start state given by index or name."""
    return SYMBOLIC_STATES.index(symbolic_state(state_key))


def reachable_compartment(slider: str) -> str:
    """The shelf compartment the sliding door leaves open (see the module docstring)."""
    if slider == "right":
        return "slider_left"
    if slider == "left":
        return "slider_right"
    raise ValueError(f"slider must be 'left' or 'right', got {slider!r}")


def _check_state(state) -> ChainState:
    if not isinstance(state, ChainState):
        raise TypeError(f"expected a ChainState (see initial_symbolic), got {type(state).__name__}")
    return state


@functools.cache
def _outcomes(task: str, s: ChainState) -> tuple[ChainState, ...]:
    held = s.grasped
    color = task_block(task)
    if task.startswith(("rotate_", "push_")) and task != "push_into_drawer":
        return (s,) if held is None and s.place(color) == "table" else ()
    if task.startswith("lift_"):
        where = task.rsplit("_", 1)[1]
        here = {"table": s.place(color) == "table",
                "slider": s.place(color) == reachable_compartment(s.slider),
                "drawer": s.place(color) == "drawer" and s.drawer == "open"}[where]
        return (s.moved(**{color: "grasped"}),) if held is None and here else ()
    if task in ("move_slider_left", "move_slider_right"):
        to = task.rsplit("_", 1)[1]
        return (replace(s, slider=to),) if held is None and s.slider != to else ()
    if task in ("open_drawer", "close_drawer"):
        frm, to = ("closed", "open") if task == "open_drawer" else ("open", "closed")
        return (replace(s, drawer=to),) if held is None and s.drawer == frm else ()
    if task.startswith("turn_"):
        value = 1 if task.startswith("turn_on_") else 0
        light = task.rsplit("_", 1)[1]  # "led" | "lightbulb"
        return (replace(s, **{light: value}),) if held is None and getattr(s, light) != value else ()
    if task == "place_in_slider":
        comp = reachable_compartment(s.slider)
        return (s.moved(**{held: comp}),) if held is not None and not s.on(comp) else ()
    if task == "place_in_drawer":
        return (s.moved(**{held: "drawer"}),) if held is not None and s.drawer == "open" else ()
    if task == "push_into_drawer":
        if held is not None or s.drawer != "open":
            return ()
        return tuple(s.moved(**{c: "drawer"}) for c in s.on("table"))
    if task == "stack_block":
        if held is None:
            return ()
        return tuple(s.moved(**{held: "stacked_top", c: "stacked_bottom"}) for c in s.on("table"))
    if task == "unstack_block":
        if held is not None or not s.on("stacked_top"):
            return ()
        return (s.moved(**{s.on("stacked_top")[0]: "table", s.on("stacked_bottom")[0]: "table"}),)
    raise AssertionError(task)  # unreachable: every task is handled above


def outcomes(task: str, state: ChainState) -> tuple[ChainState, ...]:
    """Every state ``task`` can lead to from ``state``: none when its precondition fails, more
    than one for push_into_drawer / stack_block with a choice of block (red/blue/pink order)."""
    return _outcomes(check_task(task), _check_state(state))


def precondition_holds(task: str, state: ChainState) -> bool:
    """Whether ``task`` can be done in ``state`` (CALVIN's precondition, our slider geometry)."""
    return bool(outcomes(task, state))


def apply(task: str, state: ChainState) -> ChainState:
    """The state after ``task``; where the task leaves a choice of block, the first in
    red/blue/pink order. A ValueError when its precondition does not hold."""
    outs = outcomes(task, state)
    if not outs:
        raise ValueError(f"the precondition of {task!r} does not hold in state {state.name}")
    return outs[0]


def _check_length(length) -> int:
    if isinstance(length, bool) or not isinstance(length, (int, np.integer)) or not 1 <= length <= len(CATEGORIES):
        raise ValueError(f"chain length {length!r} is invalid; valid: an integer 1..{len(CATEGORIES)} "
                         f"(the number of task categories)")
    return int(length)


def is_valid_chain(state: ChainState | int | str, tasks) -> bool:
    """Whether ``tasks`` is a chain from ``state`` (a ChainState or a start state's index or name):
    categories pairwise different and every step with exactly one outcome."""
    s = state if isinstance(state, ChainState) else initial_symbolic(state)
    cats = [task_category(t) for t in tasks]
    if len(set(cats)) != len(cats):
        return False
    for t in tasks:
        outs = _outcomes(t, s)
        if len(outs) != 1:
            return False
        s = outs[0]
    return True


@functools.cache
def _count(s: ChainState, used: int, remaining: int) -> int:
    if remaining == 0:
        return 1
    total = 0
    for task, bit in _TASK_BITS:
        if not used & bit:
            outs = _outcomes(task, s)
            if len(outs) == 1:
                total += _count(outs[0], used | bit, remaining - 1)
    return total


def count_chains(state_key: int | str, length: int = 5) -> int:
    """The number of different valid chains of ``length`` tasks from a start state."""
    return _count(initial_symbolic(state_key), 0, _check_length(length))


def _sample(s: ChainState, length: int, rng: np.random.Generator) -> tuple[str, ...]:
    total = _count(s, 0, length)
    if total == 0:
        raise ValueError(f"no valid chain of {length} tasks exists from start state {s.name}")
    tasks: list[str] = []
    used = 0
    for remaining in range(length, 0, -1):
        r = int(rng.integers(_count(s, used, remaining)))
        for task, bit in _TASK_BITS:
            if used & bit:
                continue
            outs = _outcomes(task, s)
            if len(outs) != 1:
                continue
            r -= _count(outs[0], used | bit, remaining - 1)
            if r < 0:
                tasks.append(task)
                used |= bit
                s = outs[0]
                break
        else:
            raise AssertionError("counts and candidates disagree")  # unreachable
    return tuple(tasks)


def sample_chain(state_key: int | str, length: int = 5, rng: np.random.Generator | None = None) -> tuple[str, ...]:
    """A chain drawn uniformly among the valid chains from a start state; ``rng`` defaults to a
    generator seeded by the start state's index (so the result is deterministic). A ValueError
    when the state admits no chain of that length."""
    length = _check_length(length)
    s = initial_symbolic(state_key)
    if rng is None:
        rng = np.random.default_rng(state_index(state_key))
    return _sample(s, length, rng)


@dataclass(frozen=True)
class Chain:
    index: int  # position k in the list
    state_index: int  # 0..191, into sim.start_states.SYMBOLIC_STATES
    state_name: str
    tasks: tuple[str, ...]


def feasible_states(length: int = 5) -> tuple[int, ...]:
    """The indices of the start states from which a chain of ``length`` tasks exists."""
    length = _check_length(length)
    return tuple(i for i in range(len(SYMBOLIC_STATES)) if count_chains(i, length) > 0)


def _check_int(name: str, value, low: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def chains(n: int = 1000, length: int = 5, seed: int = 0) -> list[Chain]:
    """n chains spread evenly over the start states that admit one (states without a chain of
    ``length`` are skipped), in an order shuffled by ``seed``. Chain k depends only on its state,
    k and seed: the list for a smaller n is a prefix of the list for a larger one."""
    n, length, seed = _check_int("n", n), _check_length(length), _check_int("seed", seed)
    ok = feasible_states(length)
    if not ok:
        raise ValueError(f"no start state admits a chain of {length} tasks")
    order = np.random.default_rng(seed).permutation(np.array(ok))
    out = []
    for k in range(n):
        i = int(order[k % len(order)])
        s = initial_symbolic(i)
        out.append(Chain(k, i, s.name, _sample(s, length, np.random.default_rng([seed, i, k]))))
    return out


def first_tasks(n: int = 1000, seed: int = 0) -> list[tuple[int, str]]:
    """(start state index, task) for the single-instruction protocol from the neutral pose: the
    first task of each of ``chains(n, 5, seed)``."""
    return [(c.state_index, c.tasks[0]) for c in chains(n, 5, seed)]


def _stats(cs: list[Chain]) -> str:
    first = Counter(c.tasks[0] for c in cs)
    first_cat = Counter(task_category(c.tasks[0]) for c in cs)
    every = Counter(t for c in cs for t in c.tasks)
    lines = [f"{len(cs)} chains over {len({c.state_index for c in cs})} start states",
             f"distinct first tasks: {len(first)} of {len(TASKS)}",
             "first tasks per category: " + ", ".join(f"{c} {first_cat[c]}" for c in CATEGORIES),
             f"tasks seen anywhere: {len(every)} of {len(TASKS)}"
             + (f" (never: {', '.join(t for t in TASKS if t not in every)})" if len(every) < len(TASKS) else "")]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=10, help="number of chains")
    ap.add_argument("--length", type=int, default=5, help="tasks per chain")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stats", action="store_true", help="print counts over the chains instead of the chains")
    args = ap.parse_args(argv)
    cs = chains(args.n, args.length, args.seed)
    if args.stats:
        print(_stats(cs))
        return
    for c in cs:
        print(f"{c.index}\t{c.state_index}\t{c.state_name}\t{' '.join(c.tasks)}")


if __name__ == "__main__":
    main()
