"""Block choice for the tasks that name no block: the rules on hand-made masks and on renders."""

from __future__ import annotations

import numpy as np
import pytest

from segmenters import get_segmenter
from segmenters.block_choice import HELD_POINT, RULES, TABLE_ROWS, choose_block, choose_from_masks

H = W = 84


def masks(**boxes):
    """block name -> mask with the given (r0, r1, c0, c1) box set; other blocks empty."""
    out = {b: np.zeros((H, W), bool) for b in ("red_block", "blue_block", "pink_block")}
    for name, (r0, r1, c0, c1) in boxes.items():
        out[f"{name}_block"][r0:r1, c0:c1] = True
    return out


EMPTY = masks()


def test_paper_rule_picks_the_largest_in_the_gripper_view():
    g = masks(red=(0, 5, 0, 5), blue=(10, 30, 10, 30))
    assert choose_from_masks("paper", "stack_block", g, EMPTY) == "blue_block"


def test_paper_rule_with_an_empty_gripper_view_is_an_argmax_of_zeros():
    s = masks(pink=(10, 30, 10, 30))
    assert choose_from_masks("paper", "stack_block", EMPTY, s) == "red_block"
    assert choose_from_masks("gripper_then_static", "stack_block", EMPTY, s) == "pink_block"


def test_centre_prefers_the_block_between_the_fingers():
    r, c = int(HELD_POINT[0] * H), int(HELD_POINT[1] * W)
    g = masks(red=(r - 4, r + 4, c - 4, c + 4), blue=(0, 20, 0, 30))  # blue larger, in the corner
    assert choose_from_masks("paper", "place_in_slider", g, EMPTY) == "blue_block"
    assert choose_from_masks("centre", "place_in_slider", g, EMPTY) == "red_block"
    assert choose_from_masks("task_aware", "place_in_drawer", g, EMPTY) == "red_block"


def test_task_aware_unstack_takes_the_top_of_a_stack():
    s = masks(pink=(40, 50, 40, 50), red=(50, 62, 38, 52), blue=(10, 40, 60, 84))  # pink on red; blue alone, big
    assert choose_from_masks("task_aware", "unstack_block", EMPTY, s) == "pink_block"
    assert choose_from_masks("gripper_then_static", "unstack_block", EMPTY, s) == "blue_block"


def test_task_aware_push_into_drawer_takes_the_block_on_the_table():
    top, bottom = int(TABLE_ROWS[0] * H), int(TABLE_ROWS[1] * H)
    s = masks(red=(top + 1, top + 6, 10, 15), blue=(bottom + 2, H, 0, 40))  # blue bigger but in the drawer
    assert choose_from_masks("task_aware", "push_into_drawer", EMPTY, s) == "red_block"


def test_errors_name_the_choices():
    with pytest.raises(ValueError, match="unknown block-choice rule 'biggest'; choose one of: paper, "):
        choose_from_masks("biggest", "stack_block", EMPTY, EMPTY)
    with pytest.raises(ValueError, match="task 'open_drawer' names its block; block choice is for: place_in_slider"):
        choose_from_masks("paper", "open_drawer", EMPTY, EMPTY)


@pytest.mark.parametrize("task", ["place_in_slider", "stack_block", "unstack_block", "push_into_drawer"])
def test_task_aware_finds_the_tasks_block_on_renders(task):
    """On rendered first frames (scene D, held out) the task-aware rule with ground-truth masks
    picks the block the task is about every time (measured: 1.00 on 20 frames per task and scene)."""
    from segmenters.tools.renders import load_first_steps

    frames = load_first_steps(["D"], [task], 4, seed=11)[task]
    oracle = get_segmenter("oracle")
    for i in range(len(frames)):
        pick = choose_block(oracle, frames.rgb_static[i], frames.rgb_gripper[i], task, rule="task_aware",
                            extras_static={"seg": frames.seg_static[i]}, extras_gripper={"seg": frames.seg_gripper[i]})
        assert pick == frames.aim[i], (task, i)


def test_every_rule_returns_a_block():
    for rule in RULES:
        assert choose_from_masks(rule, "unstack_block", EMPTY, EMPTY) in ("red_block", "blue_block", "pink_block")
