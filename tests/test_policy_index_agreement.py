"""policy.tools.index_agreement: per task and view, how far one mask index agrees with another's."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from policy.tools.index_agreement import agreement, main
from tests.cli_helpers import exit_code


def _index(static, gripper, windows):
    """A stand-in MaskIndex: masks (frames, pixels) of 0/1 packed into uint64 words as the index keeps them."""
    pack = lambda m: np.packbits(np.asarray(m, np.uint8), axis=1).view(np.uint64)  # noqa: E731
    return SimpleNamespace(folder="ix", windows=[SimpleNamespace(row=r, length=n) for r, n in windows],
                           windows_for=lambda task: [0] if task == "open_drawer" else [],
                           static_bits=pack(static), gripper_bits=pack(gripper))


def test_agreement_counts_empty_and_poor_masks_over_the_tasks_frames():
    full, half, none = [1] * 64, [1] * 32 + [0] * 32, [0] * 64
    ref = _index([full, full, full, full], [full, full, full, none], [(1, 3)])
    ix = _index([none, full, half, full], [none, none, half, none], [(1, 3)])
    a = agreement(ix, ref, "open_drawer")
    assert a["static"] == {"frames": 3, "empty": 0, "below_half": 0, "mean_iou": pytest.approx((1 + 0.5 + 1) / 3)}
    # frame 1 empty where the reference is not; frame 3 both empty (agree, IoU 1)
    assert a["gripper"]["empty"] == 1 and a["gripper"]["below_half"] == 1
    assert a["gripper"]["mean_iou"] == pytest.approx((0 + 0.5 + 1) / 3)
    with pytest.raises(ValueError, match="task 'close_drawer' has no window in ix"):
        agreement(ix, ref, "close_drawer")


def test_bad_task_and_missing_data_are_clear_errors(tmp_path, capsys):
    assert exit_code(main, ["--tasks", "fly"]) == 2
    assert "unknown task 'fly'" in capsys.readouterr().err
    assert exit_code(main, ["--data", str(tmp_path / "none")]) == 2
    assert "no such folder" in capsys.readouterr().err
