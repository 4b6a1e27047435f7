"""The task -> object map (sim.tasks, the one source every package reads), and what importing the
segmenters' library pulls in."""

from __future__ import annotations

import subprocess
import sys

import pytest

from sim import tasks as O


def test_objects_of_interest_are_parts_of_ground_truth_segmentation():
    from sim.parts import PART_IDS

    assert set(O.OBJECTS) <= set(PART_IDS)
    assert O.BLOCKS == tuple(f"{c}_block" for c in O.BLOCK_COLORS)


def test_every_task_has_objects_and_blocks_match_the_simulator():
    from sim.tasks import task_block

    assert set(O.TASK_OBJECTS) == set(O.TASKS)
    for task in O.TASKS:
        objs = O.task_objects(task)
        color = task_block(task)
        if color is None and task in O.BLOCK_FREE_TASKS:
            assert objs == (O.ANY_BLOCK,)
        elif color is not None:
            assert objs == (f"{color}_block",)
        else:
            assert all(o in O.OBJECTS for o in objs)
    assert set(O.BLOCK_FREE_TASKS) == {t for t in O.TASKS if task_block(t) is None and O.TASK_OBJECTS[t][0] == "block"}


@pytest.mark.parametrize("task, first", [
    ("open_drawer", "drawer_handle"), ("close_drawer", "drawer_handle"), ("move_slider_left", "slider_handle"),
    ("move_slider_right", "slider_handle"), ("turn_on_led", "button"), ("turn_off_led", "button"),
    ("turn_on_lightbulb", "switch"), ("turn_off_lightbulb", "switch"), ("lift_pink_block_drawer", "pink_block"),
    ("rotate_blue_block_left", "blue_block"), ("push_red_block_right", "red_block"),
])
def test_primary_objects(task, first):
    assert O.primary_object(task) == first


def test_lights_name_their_indicator_second():
    assert O.task_objects("turn_on_led") == ("button", "led")
    assert O.task_objects("turn_off_lightbulb") == ("switch", "lightbulb")


def test_block_free_tasks_need_a_block():
    with pytest.raises(ValueError, match="names no block.*red_block, blue_block, pink_block"):
        O.primary_object("stack_block")
    assert O.primary_object("stack_block", "pink_block") == "pink_block"
    with pytest.raises(ValueError, match="unknown block 'green_block'"):
        O.primary_object("unstack_block", "green_block")
    with pytest.raises(ValueError, match="is about 'red_block', not 'blue_block'"):
        O.primary_object("lift_red_block_table", "blue_block")


def test_unknown_task_and_object_list_choices():
    with pytest.raises(ValueError, match="unknown task 'open_door'; choose one of: rotate_red_block_right"):
        O.task_objects("open_door")
    with pytest.raises(ValueError, match="unknown object 'handle'; choose one of: red_block, .*lightbulb"):
        O.check_object("handle")


def test_library_modules_pull_in_no_simulator_and_no_heavy_library():
    """The segmenters' library reads the vocabulary (sim.tasks, sim.parts: standard library only)
    and nothing else of sim: no PyBullet, no world, no renders; nor torch, OpenCV or matplotlib."""
    code = ("import sys, segmenters, segmenters.base, segmenters.registry, segmenters.hsv, "
            "segmenters.oracle, segmenters.block_choice, segmenters.metrics\n"
            "allowed = {'sim', 'sim.tasks', 'sim.parts', 'sim.cache', 'sim.defaults', 'sim.specs'}\n"
            "bad = [m for m in sys.modules if (m.split('.')[0] == 'sim' and m not in allowed)\n"
            "       or m.split('.')[0] in ('pybullet', 'cv2', 'torch', 'matplotlib')]\n"
            "assert not bad, bad\n")
    subprocess.run([sys.executable, "-c", code], check=True)
