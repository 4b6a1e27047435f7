"""The in-domain gate's pieces: fold split, leave-fold-out scores, threshold calibration."""

from __future__ import annotations

import numpy as np
import pytest

from lang.gate import InDomainGate, calibrate_threshold, fold_ids, leave_fold_out_scores, nearest_similarity


def test_fold_ids_deal_every_task_across_folds():
    data = {"a": list("abcdef"), "b": list("ghi")}
    f = fold_ids(data, 3, seed=0)
    assert f.shape == (9,)
    assert sorted(f[:6].tolist()) == [0, 0, 1, 1, 2, 2] and sorted(f[6:].tolist()) == [0, 1, 2]
    np.testing.assert_array_equal(f, fold_ids(data, 3, seed=0))
    with pytest.raises(ValueError, match="n_folds must be >= 2"):
        fold_ids(data, 1)


def test_leave_fold_out_scores_ignore_the_own_fold():
    emb = np.array([[1, 0], [1, 0], [0, 1]], dtype=np.float32)
    # rows 0 and 1 share a fold, so row 0's nearest other-fold row is row 2
    np.testing.assert_allclose(leave_fold_out_scores(emb, np.array([0, 0, 1])), [0, 0, 0])
    np.testing.assert_allclose(leave_fold_out_scores(emb, np.array([0, 1, 1])), [1, 1, 0])


def test_calibrate_threshold_separates_in_the_middle_of_the_gap():
    cal = calibrate_threshold(np.array([0.8, 0.9, 0.7]), np.array([0.2, 0.5, 0.3]))
    assert cal["threshold"] == pytest.approx(0.6) and cal["in_domain_rejected"] == 0 and cal["ood_accepted"] == 0
    assert cal["gap"] == pytest.approx(0.2) and cal["ood_max"] == 0.5 and cal["in_domain_min"] == 0.7


def test_calibrate_threshold_with_overlap_minimises_both_errors():
    in_s = np.array([0.9, 0.85, 0.8, 0.45])  # one in-domain outlier
    ood = np.array([0.1, 0.2, 0.3, 0.5])
    cal = calibrate_threshold(in_s, ood)
    # best: reject the outlier (1/4) and accept no OOD, between 0.5 and 0.8
    assert 0.5 < cal["threshold"] < 0.8 and cal["in_domain_rejected"] == 0.25 and cal["ood_accepted"] == 0
    with pytest.raises(ValueError, match="needs in-domain and out-of-domain"):
        calibrate_threshold(in_s, np.array([]))


def test_gate_scores_are_nearest_cosines():
    refs = np.array([[1, 0], [0, 1]], dtype=np.float32)
    gate = InDomainGate(refs, 0.9)
    np.testing.assert_allclose(gate.score(np.array([[0.6, 0.8]], dtype=np.float32)), [0.8])
    with pytest.raises(ValueError, match="at least one reference"):
        nearest_similarity(refs, np.zeros((0, 2), np.float32))


def test_no_false_reject_rule_keeps_every_in_domain_score():
    from lang.gate import calibrate_threshold

    ins = [0.70, 0.80, 0.90, 0.95]
    ood = [0.30, 0.50, 0.72, 0.85]  # two out-of-domain scores above the lowest in-domain one
    c = calibrate_threshold(ins, ood, "no_false_reject")
    assert c["threshold"] == pytest.approx((0.70 + 0.50) / 2) and c["in_domain_rejected"] == 0.0
    assert c["ood_accepted"] == 0.5 and c["rule"] == "no_false_reject"
    assert calibrate_threshold([0.6], [0.7, 0.9], "no_false_reject")["threshold"] == pytest.approx(0.599)
    m = calibrate_threshold(ins, ood)  # min_errors trades a rejected phrasing for accepted OOD ones
    assert m["rule"] == "min_errors" and m["in_domain_rejected"] + m["ood_accepted"] <= 0.5
    with pytest.raises(ValueError, match="unknown gate rule 'strict'; choose one of: no_false_reject, min_errors"):
        calibrate_threshold(ins, ood, "strict")
