"""Similarity: the packed, vectorised Dice x size equals the frame-by-frame reference."""

from __future__ import annotations

import numpy as np
import pytest

from policy.similarity import pack, popcount, score_naive, scores, similarity, similarity_naive


def _masks(rng, n, h, w, p):
    return rng.random((n, h, w)) < p


@pytest.mark.parametrize("shape", [(200, 200), (84, 84), (7, 9)])
def test_pack_keeps_every_bit(rng, shape):
    m = _masks(rng, 5, *shape, 0.3)
    words = pack(m)
    assert words.dtype == np.uint64 and words.shape[0] == 5
    assert popcount(words).tolist() == m.reshape(5, -1).sum(1).tolist()
    assert np.array_equal(pack(m[0]), words[0])


def test_vectorised_scores_equal_the_naive_ones(rng):
    cands = _masks(rng, 40, 84, 84, 0.1)
    cands[3] = False  # an empty candidate scores 0
    live = _masks(rng, 1, 84, 84, 0.12)[0]
    packed = pack(cands)
    got = scores(pack(live), int(live.sum()), packed, popcount(packed))
    want = [score_naive(live, c) for c in cands]
    assert np.allclose(got, want) and got[3] == 0.0
    assert scores(pack(live & False), 0, packed, popcount(packed)).tolist() == [0.0] * 40


def test_identical_masks_score_one_and_size_penalises():
    a = np.zeros((10, 10), bool)
    a[2:6, 2:6] = True
    b = np.zeros_like(a)
    b[2:4, 2:6] = True  # half of a, inside it
    assert score_naive(a, a) == 1.0
    assert score_naive(a, b) == pytest.approx((2 * 8 / 24) * (8 / 16))


def test_alpha_weighting_and_the_empty_gripper_rule(rng):
    g, s = _masks(rng, 30, 84, 84, 0.1), _masks(rng, 30, 200, 200, 0.02)
    lg, ls = g[0] | _masks(rng, 1, 84, 84, 0.02)[0], s[0]
    pg, ps = pack(g), pack(s)
    got = similarity(pack(lg), int(lg.sum()), pack(ls), int(ls.sum()), pg, popcount(pg), ps, popcount(ps), 0.9)
    want = [similarity_naive(lg, ls, g[i], s[i], 0.9) for i in range(30)]
    assert np.allclose(got, want) and int(np.argmax(got)) == 0
    empty = np.zeros((84, 84), bool)
    got = similarity(pack(empty), 0, pack(ls), int(ls.sum()), pg, popcount(pg), ps, popcount(ps), 0.9)
    assert np.allclose(got, [score_naive(ls, x) for x in s])  # only the static view counts


def _blobs(rng, n, h, w):
    """Masks with one random rectangle each (a few rows: most packed words stay zero)."""
    out = np.zeros((n, h, w), bool)
    for m in out:
        y, x = rng.integers(0, h - 8), rng.integers(0, w - 8)
        m[y:y + rng.integers(1, 8), x:x + rng.integers(1, 8)] = True
    return out


def test_the_word_range_cut_and_the_full_width_search_find_the_naive_best_match(rng):
    from policy.tools.bench_search import CandidateSet, search_once, similarity_full_width

    for _ in range(20):
        st, gr = _blobs(rng, 60, 200, 200), _blobs(rng, 60, 84, 84)
        gr[rng.integers(60)] = False  # an empty candidate view
        qs, qg = _blobs(rng, 1, 200, 200)[0], _blobs(rng, 1, 84, 84)[0]
        if rng.random() < 0.3:
            qg[:] = False  # the static-only rule
        sb, gb = pack(st), pack(gr)
        c = CandidateSet.__new__(CandidateSet)
        c.rows, c.base, c.scale, c.sb, c.gb, c.sa, c.ga = (np.arange(60), np.arange(60), 1, sb, gb, popcount(sb),
                                                           popcount(gb))
        q = {"s": qs, "g": qg, "sb": pack(qs), "gb": pack(qg), "sa": int(qs.sum()), "ga": int(qg.sum())}
        want = [similarity_naive(qg, qs, gr[i], st[i], 0.9) for i in range(60)]
        cut = similarity(q["gb"], q["ga"], q["sb"], q["sa"], gb, c.ga, sb, c.sa, 0.9)
        full = similarity_full_width(q["gb"], q["ga"], q["sb"], q["sa"], gb, c.ga, sb, c.sa, 0.9)
        assert np.allclose(cut, want) and np.allclose(full, want)
        best = {impl: search_once(impl, c, q, 0.9)[0] for impl in ("naive", "packed-full", "packed")}
        assert want[best["packed"]] == max(want) == want[best["naive"]] == want[best["packed-full"]]


def test_best_match_is_the_exhaustive_argmax_ties_included():
    from policy.similarity import AreaOrder, best_match, pack, popcount, similarity, spans, upper_bound

    rng = np.random.default_rng(0)
    n = 3000
    # masks of varied sizes: random rectangles in both views, some empty; then exact duplicates (ties)
    def masks(h, w, k):
        out = np.zeros((k, h, w), bool)
        for i in range(k):
            if rng.random() < 0.1:
                continue
            y, x = rng.integers(0, h - 4), rng.integers(0, w - 4)
            out[i, y:y + rng.integers(2, h // 3), x:x + rng.integers(2, w // 3)] = True
        return out
    g, s = masks(84, 84, n), masks(200, 200, n)
    g[2000:2300], s[2000:2300] = g[100:400], s[100:400]  # duplicates later in the list: ties
    cg, cs = pack(g), pack(s)
    cga, csa = popcount(cg), popcount(cs)
    gsp, ssp = spans(cg), spans(cs)
    areas_order = AreaOrder(cga, csa)
    assert (ssp[csa == 0] == 0).all() and all(cs[k, ssp[k, 0]] and cs[k, ssp[k, 1] - 1]
                                              for k in np.flatnonzero(csa)[:50])
    tighter = []
    for q in list(range(0, 3000, 97)) + [150, 2100]:
        for live_g in (g[q], np.zeros((84, 84), bool)):  # with and without a gripper mask
            gb, sb = pack(live_g), pack(s[q])
            ga, sa = int(popcount(gb[None])[0]), int(popcount(sb[None])[0])
            sims = similarity(gb, ga, sb, sa, cg, cga, cs, csa, 0.8)
            area = upper_bound(ga, sa, cga, csa, 0.8)
            band = upper_bound(ga, sa, cga, csa, 0.8, gb, sb, gsp, ssp)
            assert (area >= sims).all() and (band >= sims).all() and (band <= area).all()
            if sa:
                tighter.append((band < area).mean())
            for chunk in (8, 64, 256):
                for spans_ in ((None, None), (gsp, ssp)):
                    for order in (None, areas_order):
                        i, score = best_match(gb, ga, sb, sa, cg, cga, cs, csa, 0.8, chunk=chunk, min_candidates=0,
                                              cand_gripper_spans=spans_[0], cand_static_spans=spans_[1], order=order)
                        assert i == int(np.argmax(sims)) and score == sims.max(), (q, chunk, order is None)
    assert np.mean(tighter) > 0.3  # the spans tighten most bounds
