"""The 34 CALVIN tasks: names, categories and the objects they are about.

This module is pure data so that every package (and the instruction-set files) can agree on
task names without importing PyBullet.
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
