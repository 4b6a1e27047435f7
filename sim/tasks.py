"""The 34 CALVIN tasks: names, categories and the objects they are about. One source of truth.

This module is pure data (standard library only) so that every package, the segmenters'
library included, and the instruction-set files agree on task names, block colours and the
objects of interest without importing PyBullet. The part ids of ground-truth segmentation
are ``sim.parts.PART_IDS``.
"""

from __future__ import annotations

BLOCK_COLORS: tuple[str, ...] = ("red", "blue", "pink")

TASKS: tuple[str, ...] = (
    *(f"rotate_{c}_block_{d}" for c in BLOCK_COLORS for d in ("right", "left")),
    *(f"push_{c}_block_{d}" for c in BLOCK_COLORS for d in ("right", "left")),
    "move_slider_left",
    "move_slider_right",
    "open_drawer",
    "close_drawer",
    *(f"lift_{c}_block_table" for c in BLOCK_COLORS),
    *(f"lift_{c}_block_slider" for c in BLOCK_COLORS),
    *(f"lift_{c}_block_drawer" for c in BLOCK_COLORS),
    "place_in_slider",
    "place_in_drawer",
    "push_into_drawer",
    "stack_block",
    "unstack_block",
    "turn_on_lightbulb",
    "turn_off_lightbulb",
    "turn_on_led",
    "turn_off_led",
)
assert len(TASKS) == 34 and len(set(TASKS)) == 34

# CALVIN's chain categories: a chain of five never holds two tasks of one category.
_CATEGORY_PREFIXES: tuple[tuple[str, str], ...] = (
    ("rotate_", "rotate_push"),
    ("push_into_drawer", "push_into_drawer"),
    ("push_", "rotate_push"),
    ("move_slider", "slider"),
    ("open_drawer", "drawer"),
    ("close_drawer", "drawer"),
    ("place_in", "place"),
    ("stack_block", "stack"),
    ("unstack_block", "unstack"),
    ("turn_", "lights"),
)


def task_category(task: str) -> str:
    """The chain category of a task (rotate/push, slider, drawer, lift-table, ...)."""
    check_task(task)
    if task.startswith("lift_"):
        return "lift_" + task.rsplit("_", 1)[1]
    for prefix, category in _CATEGORY_PREFIXES:
        if task.startswith(prefix):
            return category
    raise AssertionError(task)  # unreachable: every task has a category


def task_block(task: str) -> str | None:
    """The block colour a task names, or None for tasks that name no block."""
    check_task(task)
    for color in BLOCK_COLORS:
        if f"_{color}_" in task:
            return color
    return None


def check_task(task: str) -> str:
    """Return ``task`` if it is one of the 34, else raise a ValueError listing the choices."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; choose one of: {', '.join(TASKS)}")
    return task


# ------------------------------------------------------------------------------ objects of interest
BLOCKS: tuple[str, ...] = tuple(f"{c}_block" for c in BLOCK_COLORS)

# Everything a segmenter query may ask for: the objects of interest of the 34 tasks (parts of sim.parts).
OBJECTS: tuple[str, ...] = (*BLOCKS, "drawer_handle", "slider_handle", "button", "switch", "led", "lightbulb")

# Tasks whose instruction names no block: the block is chosen from the first frame
# (segmenters.block_choice).
BLOCK_FREE_TASKS: tuple[str, ...] = ("place_in_slider", "place_in_drawer", "push_into_drawer", "stack_block",
                                     "unstack_block")
ANY_BLOCK = "block"  # placeholder in TASK_OBJECTS for "one of BLOCKS, chosen at the first frame"


def _objects_of(task: str) -> tuple[str, ...]:
    if task in BLOCK_FREE_TASKS:
        return (ANY_BLOCK,)
    color = task_block(task)
    if color is not None:
        return (f"{color}_block",)
    if task.startswith("move_slider"):
        return ("slider_handle",)
    if task.endswith("_drawer"):
        return ("drawer_handle",)
    # The robot acts on the button and the switch; the LED and the lightbulb only show the result.
    # The first object is the one to segment; the second is the indicator, as an alternative.
    if task.endswith("_led"):
        return ("button", "led")
    if task.endswith("_lightbulb"):
        return ("switch", "lightbulb")
    raise AssertionError(f"no object of interest for task {task!r}")  # unreachable for the 34 tasks


# task -> objects of interest, the first being the one the policy segments.
TASK_OBJECTS: dict[str, tuple[str, ...]] = {t: _objects_of(t) for t in TASKS}


def check_object(name: str) -> str:
    """Return ``name`` if a query may ask for it, else raise a ValueError listing the choices."""
    if name not in OBJECTS:
        raise ValueError(f"unknown object {name!r}; choose one of: {', '.join(OBJECTS)}")
    return name


def task_objects(task: str) -> tuple[str, ...]:
    """Objects of interest of ``task``, primary first; ``("block",)`` for tasks that name no block."""
    return TASK_OBJECTS[check_task(task)]


def primary_object(task: str, block: str | None = None) -> str:
    """The object to segment for ``task``. Tasks that name no block need ``block`` (e.g. "red_block",
    chosen with segmenters.block_choice.choose_block); for other tasks ``block`` must be None or agree."""
    first = task_objects(task)[0]
    if first == ANY_BLOCK:
        if block is None:
            raise ValueError(f"task {task!r} names no block: pass block= (one of: {', '.join(BLOCKS)}), "
                             f"e.g. from segmenters.block_choice.choose_block")
        if block not in BLOCKS:
            raise ValueError(f"unknown block {block!r}; choose one of: {', '.join(BLOCKS)}")
        return block
    if block is not None and block != first:
        raise ValueError(f"task {task!r} is about {first!r}, not {block!r}")
    return first
