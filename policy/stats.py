"""Intervals and paired tests of evaluation results, from statsmodels and scipy (nothing hand-written).

- ``wilson(k, n)``: the 95 % Wilson score interval of a success rate (statsmodels' proportion_confint);
- ``mean_ci(values)``: the 95 % t interval of a mean (scipy), for chains' average length;
- ``mcnemar(a, b)``: the exact McNemar test of two paired success lists (statsmodels);
- ``paired_bootstrap(x, y)``: a paired bootstrap interval (BCa) of mean(x) - mean(y) (scipy);
- ``paired_ratio_bootstrap(x, y)``: the same of mean(x) / mean(y), a robustness (scipy);
- ``adjust(pvalues)``: p-values corrected for the number of comparisons (Holm, statsmodels).

The libraries are imported when first called, so importing this module costs nothing.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

CONFIDENCE = 0.95
ALPHA = 1 - CONFIDENCE


def wilson(successes: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate (0..1); (0, 1) when there is no trial."""
    if n == 0:
        return (0.0, 1.0)
    from statsmodels.stats.proportion import proportion_confint

    lo, hi = proportion_confint(int(successes), int(n), alpha=ALPHA, method="wilson")
    return (max(0.0, float(lo)), min(1.0, float(hi)))


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """95 % t interval of the mean of ``values`` (the mean itself for fewer than two values or no spread)."""
    x = np.asarray(values, dtype=float)
    if len(x) == 0:
        return (0.0, 0.0)
    mean = float(x.mean())
    if len(x) < 2 or float(x.std()) == 0.0:
        return (mean, mean)
    from scipy import stats

    lo, hi = stats.t.interval(CONFIDENCE, len(x) - 1, loc=mean, scale=stats.sem(x))
    return (float(lo), float(hi))


def _paired(a, b) -> tuple[np.ndarray, np.ndarray]:
    """Two equally long arrays; dicts are paired on their shared keys (in sorted order)."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        keys = sorted(set(a) & set(b))
        a, b = [a[k] for k in keys], [b[k] for k in keys]
    x, y = np.asarray(a), np.asarray(b)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"paired samples must be two equally long lists, got shapes {x.shape} and {y.shape}")
    return x, y


def mcnemar(a: Sequence[bool] | Mapping[Any, bool], b: Sequence[bool] | Mapping[Any, bool]) -> dict[str, Any]:
    """Exact McNemar test of two paired success lists (or dicts keyed by episode: their shared keys):
    ``{"n", "only_a", "only_b", "both", "neither", "p"}``; p is 1 when no pair disagrees."""
    x, y = _paired(a, b)
    x, y = x.astype(bool), y.astype(bool)
    table = [[int((x & y).sum()), int((x & ~y).sum())], [int((~x & y).sum()), int((~x & ~y).sum())]]
    only_a, only_b = table[0][1], table[1][0]
    p = 1.0
    if only_a + only_b:
        from statsmodels.stats.contingency_tables import mcnemar as sm_mcnemar

        p = float(sm_mcnemar(table, exact=True).pvalue)
    return {"n": int(len(x)), "only_a": only_a, "only_b": only_b, "both": table[0][0], "neither": table[1][1],
            "p": min(1.0, p)}


def paired_bootstrap(x: Sequence[float] | Mapping[Any, float], y: Sequence[float] | Mapping[Any, float], *,
                     seed: int = 0, resamples: int = 9999, confidence: float = CONFIDENCE) -> dict[str, Any]:
    """mean(x) - mean(y) over paired samples, with a paired bootstrap interval at ``confidence`` (scipy, BCa;
    percentile when BCa is undefined): ``{"n", "diff", "ci95", "method"}`` (``ci95``: the interval at
    ``confidence``, 95 % unless asked otherwise, e.g. widened for several comparisons)."""
    a, b = _paired(x, y)
    a, b = a.astype(float), b.astype(float)
    diff = float(a.mean() - b.mean()) if len(a) else 0.0
    if len(a) < 2 or np.all(a - b == (a - b)[0]):
        return {"n": int(len(a)), "diff": diff, "ci95": [diff, diff], "method": "degenerate"}

    def stat(u, v, axis=-1):
        return np.mean(u, axis=axis) - np.mean(v, axis=axis)

    ci, method = _bootstrap(a, b, stat, seed, resamples, confidence)
    return {"n": int(len(a)), "diff": diff, "ci95": ci or [diff, diff], "method": method}


def paired_ratio_bootstrap(x: Sequence[float] | Mapping[Any, float], y: Sequence[float] | Mapping[Any, float], *,
                           seed: int = 0, resamples: int = 9999,
                           confidence: float = CONFIDENCE) -> dict[str, Any] | None:
    """mean(x) / mean(y) over paired samples (a robustness: success under a shift over clean success on the
    same episodes), with its paired bootstrap interval at ``confidence`` (scipy, BCa; percentile when BCa is
    undefined): ``{"n", "ratio", "ci95", "method"}``; None when mean(y) is 0 (no ratio)."""
    a, b = _paired(x, y)
    a, b = a.astype(float), b.astype(float)
    if not len(a) or b.mean() == 0:
        return None
    ratio = float(a.mean() / b.mean())
    if len(a) < 2 or np.array_equal(a, b):
        return {"n": int(len(a)), "ratio": ratio, "ci95": [ratio, ratio], "method": "degenerate"}

    def stat(u, v, axis=-1):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.mean(u, axis=axis) / np.mean(v, axis=axis)

    ci, method = _bootstrap(a, b, stat, seed, resamples, confidence)
    return {"n": int(len(a)), "ratio": ratio, "ci95": ci or [ratio, ratio], "method": method}


def _bootstrap(a, b, stat, seed, resamples, confidence) -> tuple[list[float] | None, str]:
    """scipy's paired bootstrap interval of ``stat``: BCa, else percentile, else (None, "degenerate")."""
    import warnings

    from scipy import stats

    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = stats.bootstrap((a, b), stat, paired=True, vectorized=True, n_resamples=resamples,
                                  confidence_level=confidence, method=method, rng=np.random.default_rng(seed))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if np.isfinite(lo) and np.isfinite(hi):
            return [lo, hi], method
    return None, "degenerate"


def adjust(pvalues: Sequence[float], method: str = "holm") -> list[float]:
    """p-values adjusted for the number of comparisons (Holm by default; any statsmodels multipletests
    method). An empty list gives an empty list."""
    if len(pvalues) == 0:
        return []
    from statsmodels.stats.multitest import multipletests

    return [float(p) for p in multipletests(list(pvalues), alpha=ALPHA, method=method)[1]]
