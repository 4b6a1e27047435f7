"""SearchPolicy on a small synthetic index: search, tracking, re-search, switching, modes, gripper hold."""

from __future__ import annotations

import numpy as np
import pytest

from policy.config import SearchConfig, parse_search
from policy.index import IndexedWindow, MaskIndex, write_index
from policy.search_policy import SearchPolicy, is_grasping
from policy.similarity import pack, popcount
from segmenters.base import Segmenter

L = 12  # frames per synthetic window


class ChannelSegmenter(Segmenter):
    """Test double: the mask is wherever the image's red channel is set (the 'scene' draws masks)."""

    name = "channel"
    summary = "red channel > 127"
    options = ()

    def _segment(self, image, view, query, extras):
        return image[..., 0] > 127


def _square(h, y, x, r):
    m = np.zeros((h, h), bool)
    m[max(0, y - r):y + r, max(0, x - r):x + r] = True
    return m


def _frame_masks(kind: int, k: int):
    """Static and gripper masks of frame k of a window of ``kind``: a square moving along a path."""
    static = _square(200, 40 + 10 * kind, 20 + 10 * k, 6)
    gripper = _square(84, 42, 10 + 4 * k + 20 * kind, 8) if k >= 4 else np.zeros((84, 84), bool)
    return static, gripper


def _obs(static, gripper, robot_obs=None):
    img = lambda m: np.repeat((m * 255).astype(np.uint8)[..., None], 3, axis=2)  # noqa: E731
    return {"rgb_static": img(static), "rgb_gripper": img(gripper),
            "robot_obs": robot_obs if robot_obs is not None else np.zeros(15)}


@pytest.fixture()
def index(tmp_path):
    specs = [("open_drawer", "A", 0, None, None), ("open_drawer", "B", 1, None, None),
             ("lift_red_block_table", "B", 0, "red", "small"), ("lift_pink_block_table", "B", 1, "pink", "middle"),
             ("lift_red_block_table", "C", 0, "red", "big")]
    windows, st, gr, act, rel, ro = [], [], [], [], [], []
    for i, (task, scene, kind, block, size) in enumerate(specs):
        windows.append(IndexedWindow(task, scene, task, i * L, i * L + L - 1, block, size, i * L, L))
        for k in range(L):
            s, g = _frame_masks(kind, k)
            st.append(s)
            gr.append(g)
            act.append([0.1 * i, 0.0, 0.5, 0, 0, 0, 1.0 if k < 8 else -1.0])  # absolute: encodes the window
            rel.append([k / L, 0, 0, 0, 0, 0, 1.0 if k < 8 else -1.0])  # relative: encodes the offset
            ro.append(np.zeros(15))
    sb, gb = pack(np.stack(st)), pack(np.stack(gr))
    arrays = {"static_bits": sb, "static_area": popcount(sb), "gripper_bits": gb, "gripper_area": popcount(gb),
              "actions": np.array(act), "rel_actions": np.array(rel), "robot_obs": np.array(ro)}
    write_index(tmp_path / "ix", windows, arrays, {"synthetic": True})
    return MaskIndex(tmp_path / "ix")


def _policy(index, **over):
    return SearchPolicy(index, ChannelSegmenter(), SearchConfig(fraction=1.0, stride=1, **over))


def test_first_search_finds_the_matching_window_and_replays_it(index):
    pol = _policy(index)
    obs = _obs(*_frame_masks(1, 0))
    pol.reset("open_drawer", obs, "open the drawer")
    action, mode = pol.act(obs)
    assert pol.window == 1 and mode == "absolute" and action[0] == pytest.approx(0.1)
    assert pol.trace[0]["searched"] and pol.trace[0]["switched"] and pol.trace[0]["score"] == pytest.approx(1.0)
    for k in range(1, 7):  # the live state follows the trajectory: no re-search, offsets advance
        action, mode = pol.act(_obs(*_frame_masks(1, k)))
        assert pol.trace[-1]["offset"] == k and not pol.trace[-1]["searched"]
        # relative actions once the gripper view sees the object with a high score
        assert mode == ("relative" if k >= 4 else "absolute")
        if mode == "relative":
            assert action[0] == pytest.approx(k / L)


def test_divergence_triggers_a_search_and_a_switch(index):
    pol = _policy(index)
    pol.reset("open_drawer", _obs(*_frame_masks(1, 0)))
    for k in range(3):
        pol.act(_obs(*_frame_masks(1, k)))
    pol.act(_obs(*_frame_masks(0, 7)))  # now the live state looks like window 0 at offset 7
    rec = pol.trace[-1]
    assert rec["searched"] and rec["switched"] and rec["std"] >= 0.03
    assert pol.window == 0 and rec["offset"] == 7


def test_running_out_of_actions_forces_a_switch(index):
    pol = _policy(index)
    pol.reset("open_drawer", _obs(*_frame_masks(1, 0)))
    for k in range(L):
        pol.act(_obs(*_frame_masks(1, k)))
    pol.act(_obs(*_frame_masks(1, L - 1)))
    assert pol.trace[-1]["exhausted"] and pol.trace[-1]["switched"]


def test_gripper_stays_closed_across_a_switch_while_holding(index):
    holding = np.zeros(15)
    holding[6], holding[14] = 0.04, -1.0  # fingers stopped 4 cm apart after a close command
    assert is_grasping(holding) and not is_grasping(np.zeros(15))
    pol = _policy(index)
    obs = _obs(*_frame_masks(1, 0), robot_obs=holding)
    pol.reset("open_drawer", obs)
    action, _ = pol.act(obs)
    assert action[6] == -1.0 and pol.hold  # the trajectory opens (k < 8), the policy keeps holding
    off = _policy(index, hold_grasp=False)
    off.reset("open_drawer", obs)
    assert off.act(obs)[0][6] == 1.0


def test_blocks_are_matched_across_scenes_by_size_or_colour(index):
    size = _policy(index)  # live scene D: red is middle -> B's pink (middle), C has no middle red
    assert size.candidate_windows("lift_red_block_table", "red") == [3]
    colour = _policy(index, block_match="colour")
    assert colour.candidate_windows("lift_red_block_table", "red") == [2, 4]


def test_fraction_keeps_at_least_one_window_per_task_and_scene_deterministically(index):
    pol = SearchPolicy(index, ChannelSegmenter(), SearchConfig(fraction=0.01, seed=3))
    assert pol.candidate_windows("open_drawer", None) == [0, 1]
    c = pol.candidates("open_drawer", None)
    assert c.offset.tolist() == [0, 4, 8] * 2  # stride 4 within 12 frames
    from policy.base import NoDemonstration

    with pytest.raises(NoDemonstration, match="no demonstration"):  # the protocol fails the subtask on it
        pol.candidates("turn_on_led", None)


def test_search_presets_and_options():
    assert parse_search("paper") == SearchConfig()
    full = parse_search("full:alpha=0.99,block_match=colour,hold_grasp=false")
    assert (full.fraction, full.stride, full.alpha, full.block_match, full.hold_grasp) == (1.0, 1, 0.99, "colour",
                                                                                            False)
    for bad, msg in (("fast", "unknown search preset"), ("paper:beta=1", "bad search option"),
                     ("paper:alpha=x", "must be a float"), ("paper:block_match=shape", "unknown block_match"),
                     ("paper:fraction=0", "fraction")):
        with pytest.raises(ValueError, match=msg):
            parse_search(bad)


def test_act_before_reset_is_an_error(index):
    with pytest.raises(RuntimeError, match="reset"):
        _policy(index).act(_obs(*_frame_masks(0, 0)))


def test_switch_margin_keeps_the_trajectory_unless_clearly_beaten(index):
    pol = _policy(index, switch_margin=1.5)  # nothing beats the tracking score by 1.5
    pol.reset("open_drawer", _obs(*_frame_masks(1, 0)))
    for k in range(3):
        pol.act(_obs(*_frame_masks(1, k)))
    pol.act(_obs(*_frame_masks(0, 7)))
    assert pol.trace[-1]["searched"] and not pol.trace[-1]["switched"] and pol.window == 1


def test_lost_search_searches_while_tracking_scores_stay_zero(index):
    blank = _obs(np.zeros((200, 200), bool), np.zeros((84, 84), bool))
    for lost, searched in ((False, 0), (True, 4)):
        pol = _policy(index, lost_search=lost)
        pol.reset("open_drawer", _obs(*_frame_masks(1, 0)))
        pol.act(_obs(*_frame_masks(1, 0)))
        for _ in range(5):  # nothing visible: scores 0, their std 0, below both thresholds
            pol.act(blank)
        assert sum(r["searched"] for r in pol.trace[1:]) == searched, lost  # steps 2-5: two zero scores in a row


def test_sticky_relative_never_returns_to_absolute_actions(index):
    for sticky, mode in ((False, "absolute"), (True, "relative")):
        pol = _policy(index, sticky_relative=sticky)
        pol.reset("open_drawer", _obs(*_frame_masks(1, 0)))
        for k in range(6):
            pol.act(_obs(*_frame_masks(1, k)))
        assert pol.trace[-1]["mode"] == "relative"
        static, _ = _frame_masks(1, 6)
        assert pol.act(_obs(static, np.zeros((84, 84), bool)))[1] == mode  # the gripper view lost the object


def test_give_up_after_repeated_exhaustion_on_the_same_frame(index):
    pol = _policy(index, give_up=2)
    last = _obs(*_frame_masks(1, L - 1))
    pol.reset("open_drawer", _obs(*_frame_masks(1, 0)))
    for k in range(L):
        pol.act(_obs(*_frame_masks(1, k)))
    steps = 0
    while pol.gave_up is None and steps < 20:  # the live state stays at the window's end: re-matched each time
        pol.act(last)
        steps += 1
    assert pol.gave_up and "stuck" in pol.gave_up and steps == 3
    never = _policy(index)
    never.reset("open_drawer", last)
    for _ in range(3 * L):
        never.act(last)
    assert never.gave_up is None


def test_min_remaining_keeps_the_last_frames_out_of_the_search(index):
    pol = _policy(index, min_remaining=4)
    c = pol.candidates("open_drawer", None)
    assert c.offset.max() == L - 1 - 4


def test_min_dwell_holds_a_new_trajectory_for_its_steps(index):
    """Right after a switch the std rule would search again; min_dwell waits (but not past the window's end)."""
    for dwell, searched in ((0, True), (3, False)):
        pol = _policy(index, min_dwell=dwell)
        pol.reset("open_drawer", _obs(*_frame_masks(1, 0)))
        for k in range(3):
            pol.act(_obs(*_frame_masks(1, k)))
        pol.act(_obs(*_frame_masks(0, 7)))  # a switch to window 0
        assert pol.trace[-1]["switched"] and pol.window == 0
        pol.act(_obs(*_frame_masks(0, 8)))
        pol.act(_obs(*_frame_masks(1, 2)))  # diverges at once: a search, unless dwelling
        assert pol.trace[-1]["searched"] is searched and pol.trace[-1]["dwelling"] is (not searched)
    pol = _policy(index, min_dwell=100)
    pol.reset("open_drawer", _obs(*_frame_masks(1, 0)))
    for k in range(L + 1):
        pol.act(_obs(*_frame_masks(1, min(k, L - 1))))
    assert pol.trace[-1]["exhausted"] and pol.trace[-1]["searched"]  # running out still searches


def test_flat_search_searches_when_the_score_stays_low_and_flat(index):
    faint = _obs(np.zeros((200, 200), bool), np.zeros((84, 84), bool))
    for n, expected in ((0, 0), (3, 2)):
        pol = _policy(index, flat_search=n)
        pol.reset("open_drawer", _obs(*_frame_masks(1, 0)))
        pol.act(_obs(*_frame_masks(1, 0)))
        for _ in range(6):  # score 0 each step: its std 0 never reaches a threshold
            pol.act(faint)
        assert sum(r["searched"] for r in pol.trace[1:]) == expected, n  # after 3 flat steps, then 3 more
    with pytest.raises(ValueError, match="flat_search=1"):
        SearchConfig(flat_search=1)
    with pytest.raises(ValueError, match="min_dwell=-1"):
        SearchConfig(min_dwell=-1)


def test_gripper_match_searches_frames_whose_gripper_command_matches(index):
    closed = np.zeros(15)
    closed[14] = -1.0  # the live gripper's last command: close
    pol = _policy(index, gripper_match=True)
    pol.reset("open_drawer", _obs(*_frame_masks(1, 0), robot_obs=closed))
    frames = pol.searched_frames(closed)
    assert frames.closed.all() and set(frames.offset) == set(range(9, L))  # commands close from offset 8 on
    assert pol.searched_frames(np.zeros(15)).offset.max() == 8
    pol.act(_obs(*_frame_masks(1, 0), robot_obs=closed))
    assert pol.i - 1 == 0 and pol.window in (0, 1)  # the first search replays from the window's start
    off = _policy(index)
    off.reset("open_drawer", _obs(*_frame_masks(1, 0)))
    assert off.searched_frames(closed) is off.cands
