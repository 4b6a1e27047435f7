"""What can be segmented, and which object(s) each of the 34 tasks is about.

Pure data, no simulator import: segmenters know nothing of sim (ARCHITECTURE.md). The task names
and the simulator's part ids are mirrored here; tests/test_segmenters_objects.py checks that the
mirrors equal ``sim.tasks.TASKS`` and ``sim.parts.PART_IDS``.
"""

from __future__ import annotations

BLOCK_COLORS: tuple[str, ...] = ("red", "blue", "pink")
BLOCKS: tuple[str, ...] = tuple(f"{c}_block" for c in BLOCK_COLORS)

# Everything a Query may ask for: the objects of interest of the 34 tasks.
OBJECTS: tuple[str, ...] = (*BLOCKS, "drawer_handle", "slider_handle", "button", "switch", "led", "lightbulb")

# Mirror of sim.parts.PART_IDS (the ids of ground-truth segmentation images); used by the oracle.
SIM_PART_IDS: dict[str, int] = {
    "background": 0, "desk": 1, "robot": 2, "red_block": 3, "blue_block": 4, "pink_block": 5,
    "drawer_handle": 6, "slider_handle": 7, "button": 8, "switch": 9, "led": 10, "lightbulb": 11,
    "drawer": 12, "slider": 13,
}

# Mirror of sim.tasks.TASKS, in the same order.
TASKS: tuple[str, ...] = (
    *(f"rotate_{c}_block_{d}" for c in BLOCK_COLORS for d in ("right", "left")),
    *(f"push_{c}_block_{d}" for c in BLOCK_COLORS for d in ("right", "left")),
    "move_slider_left", "move_slider_right", "open_drawer", "close_drawer",
    *(f"lift_{c}_block_table" for c in BLOCK_COLORS),
    *(f"lift_{c}_block_slider" for c in BLOCK_COLORS),
    *(f"lift_{c}_block_drawer" for c in BLOCK_COLORS),
    "place_in_slider", "place_in_drawer", "push_into_drawer", "stack_block", "unstack_block",
    "turn_on_lightbulb", "turn_off_lightbulb", "turn_on_led", "turn_off_led",
)

# Tasks whose instruction names no block: the block is chosen from the first frame
# (segmenters.block_choice).
BLOCK_FREE_TASKS: tuple[str, ...] = ("place_in_slider", "place_in_drawer", "push_into_drawer", "stack_block",
                                     "unstack_block")
ANY_BLOCK = "block"  # placeholder in TASK_OBJECTS for "one of BLOCKS, chosen at the first frame"


def _objects_of(task: str) -> tuple[str, ...]:
    if task in BLOCK_FREE_TASKS:
        return (ANY_BLOCK,)
    for color in BLOCK_COLORS:
        if f"_{color}_" in task:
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


def check_task(task: str) -> str:
    """Return ``task`` if it is one of the 34, else raise a ValueError listing the choices."""
    if task not in TASK_OBJECTS:
        raise ValueError(f"unknown task {task!r}; choose one of: {', '.join(TASKS)}")
    return task


def check_object(name: str) -> str:
    """Return ``name`` if a Query may ask for it, else raise a ValueError listing the choices."""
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
