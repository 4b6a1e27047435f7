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
