"""policy.stats: the library calls behind every interval and paired test of the reports."""

from __future__ import annotations

import numpy as np
import pytest

from policy.stats import adjust, mcnemar, mean_ci, paired_bootstrap, paired_ratio_bootstrap, wilson


def test_wilson_matches_the_textbook_values():
    lo, hi = wilson(75, 100)
    assert (round(lo, 3), round(hi, 3)) == (0.657, 0.825)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0) and wilson(0, 0) == (0.0, 1.0)


def test_exact_mcnemar_is_a_binomial_test_of_the_discordant_pairs():
    from scipy.stats import binomtest

    a = [True] * 10 + [False] * 10 + [True] * 3 + [False] * 2
    b = [True] * 10 + [False] * 10 + [False] * 3 + [True] * 2
    m = mcnemar(a, b)
    assert (m["n"], m["only_a"], m["only_b"], m["both"], m["neither"]) == (25, 3, 2, 10, 10)
    assert m["p"] == pytest.approx(binomtest(2, 5, 0.5).pvalue)
    assert mcnemar(a, a)["p"] == 1.0
    assert mcnemar({"x": True, "y": False, "z": True}, {"x": False, "y": False})["n"] == 2  # shared keys only
    with pytest.raises(ValueError, match="equally long"):
        mcnemar([True], [True, False])


def test_paired_bootstrap_interval_holds_the_difference_and_is_reproducible():
    rng = np.random.default_rng(0)
    x = rng.integers(0, 6, 200).astype(float)
    y = np.clip(x - rng.integers(0, 2, 200), 0, 5)  # y is x minus 0 or 1: a paired difference near 0.5
    r = paired_bootstrap(x, y, seed=3)
    lo, hi = r["ci95"]
    assert r["diff"] == pytest.approx(float(np.mean(x - y))) and lo < r["diff"] < hi and lo > 0
    assert paired_bootstrap(x, y, seed=3) == r  # same seed, same interval
    wide = paired_bootstrap(x, y, seed=3, confidence=0.99)["ci95"]
    assert wide[0] <= lo and wide[1] >= hi
    assert paired_bootstrap([1, 2], [0, 1])["method"] == "degenerate"  # a constant difference


def test_paired_ratio_bootstrap_interval_holds_the_robustness():
    rng = np.random.default_rng(1)
    clean = rng.random(100) < 0.9
    shifted = clean & (rng.random(100) < 0.7)  # the shift loses about a third of clean's successes
    r = paired_ratio_bootstrap(shifted, clean, seed=2)
    lo, hi = r["ci95"]
    assert r["ratio"] == pytest.approx(shifted.mean() / clean.mean()) and lo < r["ratio"] < hi < 1
    assert paired_ratio_bootstrap(shifted, clean, seed=2) == r  # same seed, same interval
    assert paired_ratio_bootstrap([True, False], [False, False]) is None  # clean solved nothing: no ratio
    same = paired_ratio_bootstrap(clean, clean)
    assert same["ratio"] == 1.0 and same["ci95"] == [1.0, 1.0] and same["method"] == "degenerate"


def test_holm_and_mean_interval():
    assert adjust([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert adjust([]) == []
    lo, hi = mean_ci([1, 2, 3, 0, 5])
    assert lo < 2.2 < hi and mean_ci([2, 2]) == (2.0, 2.0) and mean_ci([]) == (0.0, 0.0)
