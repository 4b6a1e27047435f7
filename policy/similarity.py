"""Mask similarity: Dice times the size coefficient, alpha-weighted over the gripper and static views.

    score(A, B) = dice(A, B) * size(A, B)
    dice        = 2 |A and B| / (|A| + |B|)
    size        = min(|A| / |B|, |B| / |A|)          (0 when either mask is empty)
    sim         = alpha * score(gripper) + (1 - alpha) * score(static)
                  (only the static score when the live gripper mask is empty)

Masks are stored bit-packed (``pack``: rows of uint64 words), so one live mask is scored against
every candidate frame at once with a bitwise AND and a popcount (``np.bitwise_count``). Only the
words between the live mask's first and last set word can intersect, so only those columns of
the candidates are read: an object covering a few rows of the static view costs a tenth of the
full mask.
``best_match`` finds the argmax without scoring every candidate: the intersection is at most
the smaller area, which bounds every candidate's score from the areas alone; given each
candidate's word span (``spans``: its first and last set word), the intersection is also at most
the live mask's set bits inside the two spans' overlap (a prefix sum of the live mask's words),
which is 0 for an object in other rows. The candidates with the highest bounds are scored first,
and the rest only when their bound could reach the best found. The answer is the exhaustive
one, ties included (tests/test_policy_similarity.py).
``score_naive`` is the frame-by-frame reference (boolean arrays, one pair at a time).
"""

from __future__ import annotations

import numpy as np


def pack(masks: np.ndarray) -> np.ndarray:
    """Bool masks (N, H, W) or (H, W) -> uint64 words (N, ceil(H*W / 64)) or (words,)."""
    m = np.asarray(masks, dtype=bool)
    single = m.ndim == 2
    flat = m.reshape(1 if single else m.shape[0], -1)
    bits = np.packbits(flat, axis=1)
    pad = (-bits.shape[1]) % 8
    if pad:
        bits = np.pad(bits, ((0, 0), (0, pad)))
    words = np.ascontiguousarray(bits).view(np.uint64)
    return words[0] if single else words


def spans(words: np.ndarray) -> np.ndarray:
    """Per packed mask (N, words): [first set word, last set word + 1] as (N, 2) int64; [0, 0] when empty."""
    nz = words != 0
    any_ = nz.any(axis=1)
    first = np.argmax(nz, axis=1)
    last = words.shape[1] - np.argmax(nz[:, ::-1], axis=1)
    return np.where(any_[:, None], np.stack([first, last], axis=1), 0).astype(np.int64)


def popcount(words: np.ndarray) -> np.ndarray:
    """Set bits per row of packed masks (N, words) -> (N,) int64."""
    return np.bitwise_count(words).sum(axis=-1, dtype=np.int64)


def scores(live: np.ndarray, live_area: int, candidates: np.ndarray, areas: np.ndarray, cut: bool = True) -> np.ndarray:
    """Dice x size of one packed live mask against packed candidates (N, words) with areas (N,);
    ``cut=False`` reads every word (the same numbers, slower: for the benchmark)."""
    if live_area == 0:
        return np.zeros(len(candidates))
    nz = np.flatnonzero(live)
    lo, hi = (int(nz[0]), int(nz[-1]) + 1) if cut else (0, len(live))
    inter = popcount(candidates[:, lo:hi] & live[lo:hi]).astype(np.float64)
    areas = areas.astype(np.float64)
    total = areas + live_area
    with np.errstate(divide="ignore", invalid="ignore"):
        dice = np.where(total > 0, 2.0 * inter / total, 0.0)
        size = np.where(areas > 0, np.minimum(areas, live_area) / np.maximum(areas, live_area), 0.0)
    return dice * size


def similarity(gripper: np.ndarray, gripper_area: int, static: np.ndarray, static_area: int,
               cand_gripper: np.ndarray, cand_gripper_areas: np.ndarray, cand_static: np.ndarray,
               cand_static_areas: np.ndarray, alpha: float, cut: bool = True) -> np.ndarray:
    """sim of the live frame (packed masks of both views) against every candidate frame."""
    s_static = scores(static, static_area, cand_static, cand_static_areas, cut)
    if gripper_area == 0:
        return s_static
    s_gripper = scores(gripper, gripper_area, cand_gripper, cand_gripper_areas, cut)
    return alpha * s_gripper + (1.0 - alpha) * s_static


def _bound(live_area: int, areas: np.ndarray) -> np.ndarray:
    """Upper bound of ``scores`` from the areas alone: the intersection is at most the smaller area. The
    same expressions as ``scores`` with ``inter`` replaced by ``min(areas, live_area)``, so in floating
    point too every bound is at least its score (division and multiplication round monotonically)."""
    if live_area == 0:
        return np.zeros(len(areas))
    areas = areas.astype(np.float64)
    total = areas + live_area
    small = np.minimum(areas, live_area)
    with np.errstate(divide="ignore", invalid="ignore"):
        dice = np.where(total > 0, 2.0 * small / total, 0.0)
        size = np.where(areas > 0, small / np.maximum(areas, live_area), 0.0)
    return dice * size


def _band_bound(live: np.ndarray, live_area: int, cand_spans: np.ndarray, areas: np.ndarray) -> np.ndarray:
    """Upper bound of ``scores``: the intersection is at most the live mask's set bits in the words where
    its span and the candidate's overlap, and at most the smaller area. The same expressions as
    ``scores`` with ``inter`` replaced by that bound, so every bound is at least its score."""
    if live_area == 0:
        return np.zeros(len(areas))
    cum = np.concatenate([[0], np.cumsum(np.bitwise_count(live), dtype=np.int64)])
    nz = np.flatnonzero(live)
    lo = np.maximum(cand_spans[:, 0], int(nz[0]))
    hi = np.minimum(cand_spans[:, 1], int(nz[-1]) + 1)
    inside = np.where(hi > lo, cum[np.maximum(hi, lo)] - cum[lo], 0)
    areas = areas.astype(np.float64)
    inter = np.minimum(inside.astype(np.float64), np.minimum(areas, live_area))
    total = areas + live_area
    with np.errstate(divide="ignore", invalid="ignore"):
        dice = np.where(total > 0, 2.0 * inter / total, 0.0)
        size = np.where(areas > 0, np.minimum(areas, live_area) / np.maximum(areas, live_area), 0.0)
    return dice * size


def upper_bound(gripper_area: int, static_area: int, cand_gripper_areas: np.ndarray, cand_static_areas: np.ndarray,
                alpha: float, gripper=None, static=None, cand_gripper_spans=None, cand_static_spans=None) -> np.ndarray:
    """A bound on ``similarity`` of every candidate: from the mask areas alone, or, given the live masks
    and the candidates' spans (``spans``), from the overlap of the spans too (no candidate bits read)."""
    banded = static is not None and cand_static_spans is not None
    b_static = (_band_bound(static, static_area, cand_static_spans, cand_static_areas) if banded
                else _bound(static_area, cand_static_areas))
    if gripper_area == 0:
        return b_static
    b_gripper = (_band_bound(gripper, gripper_area, cand_gripper_spans, cand_gripper_areas)
                 if gripper is not None and cand_gripper_spans is not None
                 else _bound(gripper_area, cand_gripper_areas))
    return alpha * b_gripper + (1.0 - alpha) * b_static


class AreaOrder:
    """The candidates of one set sorted by mask area, per view (made once per set, as ``spans``): with it
    ``best_match`` bounds only the candidates whose area could reach a score found first, not all."""

    def __init__(self, gripper_areas: np.ndarray, static_areas: np.ndarray) -> None:
        self.views = {}
        for name, areas in (("gripper", gripper_areas), ("static", static_areas)):
            areas = np.asarray(areas, np.int64)
            order = np.argsort(areas, kind="stable")
            self.views[name] = (order, areas[order], np.unique(areas))


def _area_slice(order: "AreaOrder", view: str, live_area: int, weight: float, rest: float, floor: float) -> np.ndarray:
    """Indices (ascending) of the candidates whose ``view`` area bound could reach ``floor``: those with
    ``weight * bound + rest >= floor`` (the other view's score is at most 1, weighted ``rest``). The bound
    is unimodal in the area, so they lie between the smallest and the largest such area."""
    idx, sorted_areas, uniq = order.views[view]
    ok = weight * _bound(live_area, uniq) + rest >= floor
    lo, hi = uniq[ok].min(), uniq[ok].max()
    return np.sort(idx[np.searchsorted(sorted_areas, lo, "left"):np.searchsorted(sorted_areas, hi, "right")])


PRUNE_CHUNK = 256  # candidates scored exactly first, by their bound (then 4x as many, and so on)
PRUNE_MIN = 2048  # below this many candidates the exhaustive search is as fast (results/performance.md)


def _scores_rows(live: np.ndarray, live_area: int, candidates: np.ndarray, areas: np.ndarray,
                 rows: np.ndarray | None) -> np.ndarray:
    """``scores`` of the candidates ``rows`` (None: all), reading only their words in the live mask's range
    (no copy of the rest of their rows); the same expressions, so the same numbers."""
    if rows is None:
        return scores(live, live_area, candidates, areas)
    if live_area == 0:
        return np.zeros(len(rows))
    nz = np.flatnonzero(live)
    lo, hi = int(nz[0]), int(nz[-1]) + 1
    inter = popcount(candidates[rows, lo:hi] & live[lo:hi]).astype(np.float64)
    areas = areas[rows].astype(np.float64)
    total = areas + live_area
    with np.errstate(divide="ignore", invalid="ignore"):
        dice = np.where(total > 0, 2.0 * inter / total, 0.0)
        size = np.where(areas > 0, np.minimum(areas, live_area) / np.maximum(areas, live_area), 0.0)
    return dice * size


def _sims(gripper, gripper_area, static, static_area, cg, cga, cs, csa, alpha, rows) -> np.ndarray:
    """``similarity`` of the candidates ``rows`` (None: all)."""
    s_static = _scores_rows(static, static_area, cs, csa, rows)
    if gripper_area == 0:
        return s_static
    return alpha * _scores_rows(gripper, gripper_area, cg, cga, rows) + (1.0 - alpha) * s_static


def best_match(gripper: np.ndarray, gripper_area: int, static: np.ndarray, static_area: int,
               cand_gripper: np.ndarray, cand_gripper_areas: np.ndarray, cand_static: np.ndarray,
               cand_static_areas: np.ndarray, alpha: float, chunk: int = PRUNE_CHUNK,
               min_candidates: int = PRUNE_MIN, cand_gripper_spans: np.ndarray | None = None,
               cand_static_spans: np.ndarray | None = None, order: AreaOrder | None = None) -> tuple[int, float]:
    """(index, sim) of the best candidate: exactly ``argmax(similarity(...))`` (the first of equal best
    ones). Branch and bound: the ``chunk`` candidates with the highest area bound are scored first; when
    the best score found beats every bound left, the search stops, else the next 4x as many are scored
    (at the end, every candidate whose bound could reach or tie the best). Fewer than
    ``min_candidates``: every candidate is scored. With the candidates' ``spans`` the bounds use them
    too (tighter; the same answer). With ``order`` (``AreaOrder`` of the candidates) the ``chunk``
    candidates nearest the live mask's area (the gripper's, or the static one's without a gripper mask)
    are scored first, and only the candidates whose area bound could reach that score are searched
    further: no per-candidate work for the others (the same answer)."""
    n = len(cand_static_areas)
    live = (gripper, gripper_area, static, static_area, cand_gripper, cand_gripper_areas, cand_static,
            cand_static_areas, alpha)
    rows = None
    if order is not None and n > max(min_candidates, 2 * chunk):
        view, live_area, weight = ("gripper", gripper_area, alpha) if gripper_area else ("static", static_area, 1.0)
        idx, sorted_areas, _ = order.views[view]
        pos = int(np.searchsorted(sorted_areas, live_area))
        lo = max(0, min(pos - chunk // 2, n - chunk))
        found = float(_sims(*live, rows=idx[lo:lo + chunk]).max())
        rows = _area_slice(order, view, live_area, weight, (1.0 - alpha) if gripper_area else 0.0, found)
    m = n if rows is None else len(rows)
    if m <= max(min_candidates, 2 * chunk):
        sims = _sims(*live, rows=rows)
        best = int(np.argmax(sims))
        return (best if rows is None else int(rows[best])), float(sims[best])
    pick = (lambda a: a) if rows is None else (lambda a: None if a is None else a[rows])
    ub = upper_bound(gripper_area, static_area, pick(cand_gripper_areas), pick(cand_static_areas), alpha, gripper,
                     static, pick(cand_gripper_spans), pick(cand_static_spans))
    at = (lambda k: k) if rows is None else (lambda k: rows[k])  # positions in ``ub`` -> candidate indices
    best_score, k = -1.0, chunk
    while True:
        if 4 * k >= m:  # the last round: everything that could reach or tie the best so far
            keep = np.flatnonzero(ub >= best_score)
            sims = _sims(*live, rows=at(keep))
            j = int(np.argmax(sims))
            return int(at(keep)[j]), float(sims[j])
        top = np.sort(np.argpartition(ub, m - k)[m - k:])  # the k highest bounds, in index order
        floor = float(ub[top].min())  # no candidate outside ``top`` is bounded above this
        sims = _sims(*live, rows=at(top))
        i = int(np.argmax(sims))
        best_score = float(sims[i])
        if best_score > floor:  # nothing outside can reach it, nor tie it
            return int(at(top)[i]), best_score
        k *= 4


def score_naive(a: np.ndarray, b: np.ndarray) -> float:
    """Dice x size of two bool masks, the plain way (the reference the packed form is tested against)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    na, nb = int(a.sum()), int(b.sum())
    if na == 0 or nb == 0:
        return 0.0
    inter = int(np.logical_and(a, b).sum())
    return (2.0 * inter / (na + nb)) * (min(na, nb) / max(na, nb))


def similarity_naive(gripper: np.ndarray, static: np.ndarray, frame_gripper: np.ndarray, frame_static: np.ndarray,
                     alpha: float) -> float:
    """sim of one live frame against one stored frame, frame by frame (reference implementation)."""
    s_static = score_naive(static, frame_static)
    if not np.asarray(gripper, bool).any():
        return s_static
    return alpha * score_naive(gripper, frame_gripper) + (1.0 - alpha) * s_static
