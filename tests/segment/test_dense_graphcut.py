import itertools

import numpy as np
import pytest

from motion4d.segment.graphcut import (
    alpha_expansion,
    color_data_cost,
    contrast_weights,
    potts_energy,
    refine_labels,
    temporal_data_cost,
)


def _brute_force(cost, pw, smoothness):
    num, h, w = cost.shape
    return min(
        potts_energy(cost, np.array(f).reshape(h, w), pw, smoothness=smoothness)
        for f in itertools.product(range(num), repeat=h * w)
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_two_labels_reach_the_global_optimum(seed):
    rng = np.random.default_rng(seed)
    img = rng.random((3, 4))
    pw = contrast_weights(img, connectivity=8)
    cost = rng.random((2, 3, 4)) * 2
    res = alpha_expansion(cost, pw, smoothness=1.0)
    assert res.energy == pytest.approx(_brute_force(cost, pw, 1.0))
    assert res.energy == pytest.approx(potts_energy(cost, res.labels, pw, smoothness=1.0))
    # one max-flow, from any start
    start = alpha_expansion(cost, pw, smoothness=1.0, labels=np.ones((3, 4), int))
    assert start.num_cycles == 1 and start.energy == pytest.approx(res.energy)


def test_three_labels_within_factor_two_and_monotone():
    rng = np.random.default_rng(5)
    pw = contrast_weights(rng.random((3, 3, 3)), connectivity=4)
    cost = rng.random((3, 3, 3))
    res = alpha_expansion(cost, pw, smoothness=0.7)
    best = _brute_force(cost, pw, 0.7)
    assert best - 1e-9 <= res.energy <= 2 * best
    assert all(b <= a + 1e-12 for a, b in zip(res.energies, res.energies[1:], strict=False))


def test_contrast_weights_follow_edges():
    img = np.zeros((10, 10), np.float32)
    img[:, 5:] = 1.0
    pw = contrast_weights(img, connectivity=4)
    right = pw.weights[0]
    assert right[0, 4] < 1e-3 * right[0, 0]  # across the edge
    assert right[0, -1] == 0.0  # outside the image
    with pytest.raises(ValueError, match="connectivity"):
        contrast_weights(img, connectivity=6)


def test_smoothing_removes_noise_and_keeps_the_edge():
    rng = np.random.default_rng(0)
    truth = np.zeros((30, 40), np.int32)
    truth[:, 20:] = 1
    img = truth.astype(np.float32) * 0.8 + 0.1
    cost = np.stack([truth != 0, truth != 1]).astype(float)
    flip = rng.random(truth.shape) < 0.2
    cost[:, flip] = cost[::-1][:, flip]  # 20 % wrong data
    res = alpha_expansion(cost, contrast_weights(img), smoothness=2.0)
    assert (res.labels == truth).mean() > 0.99
    assert (np.argmin(cost, axis=0) == truth).mean() < 0.85


def test_refine_never_raises_the_energy_and_fills_unlabelled():
    rng = np.random.default_rng(1)
    img = rng.random((20, 24, 3)).astype(np.float32)
    res = rng.random((3, 20, 24)) * 2
    labels = rng.integers(-1, 3, size=(20, 24))
    out = refine_labels(img, res, labels, propagated=np.zeros((20, 24), int))
    assert out.labels.min() >= 0
    assert out.energies[-1] <= out.energies[0]


def test_data_terms():
    img = np.zeros((4, 6, 3), np.float32)
    img[:, 3:] = 1.0
    lab = np.zeros((4, 6), int)
    lab[:, 3:] = 1
    cc = color_data_cost(img, lab, 2)
    assert cc[0, 0, 0] == 0.0 and cc[1, 0, 0] > 2.0 and cc[0, 0, 5] > 2.0
    tc = temporal_data_cost(np.array([[0, -1]]), 2)
    assert tc[:, 0, 0].tolist() == [0.0, 1.0] and tc[:, 0, 1].tolist() == [0.0, 0.0]


def test_bad_costs():
    pw = contrast_weights(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="data_cost"):
        alpha_expansion(-np.ones((2, 4, 4)), pw)
    with pytest.raises(ValueError, match="grid size"):
        alpha_expansion(np.ones((2, 4, 5)), pw)
    with pytest.raises(ValueError, match="labels"):
        alpha_expansion(np.ones((2, 4, 4)), pw, labels=np.full((4, 4), 2))


@pytest.mark.parametrize("num", [2, 3])
def test_free_mask_fixes_the_other_pixels_and_matches_brute_force(num):
    rng = np.random.default_rng(7)
    pw = contrast_weights(rng.random((3, 4)), connectivity=8)
    cost = rng.random((num, 3, 4)) * 2
    start = rng.integers(0, num, (3, 4))
    free = np.zeros((3, 4), bool)
    free[1:, 1:3] = True
    res = alpha_expansion(cost, pw, smoothness=1.0, labels=start, free=free)
    np.testing.assert_array_equal(res.labels[~free], start[~free])
    assert res.energy == pytest.approx(potts_energy(cost, res.labels, pw, smoothness=1.0))
    assert res.energies[0] == pytest.approx(potts_energy(cost, start, pw, smoothness=1.0))
    # the best labelling with the fixed pixels kept
    cells = np.flatnonzero(free)
    best = np.inf
    for f in itertools.product(range(num), repeat=len(cells)):
        lab = start.ravel().copy()
        lab[cells] = f
        best = min(best, potts_energy(cost, lab.reshape(3, 4), pw, smoothness=1.0))
    if num == 2:
        assert res.energy == pytest.approx(best)
    else:
        assert best - 1e-9 <= res.energy <= 2 * best
