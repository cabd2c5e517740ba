"""L1-optimal and Gaussian camera paths on known synthetic jitter."""

from __future__ import annotations

import numpy as np
import pytest

from motion4d.apps import (
    crop_window,
    cumulative_path,
    gaussian_path_updates,
    l1_optimal_updates,
    limit_to_crop,
)
from motion4d.synth import make_shaky_video


def _corner_jerk(paths: np.ndarray, width: int, height: int) -> float:
    corners = np.array([[0, 0, 1], [width, 0, 1], [width, height, 1], [0, height, 1]], float)
    pts = np.einsum("tij,kj->tki", paths, corners)
    pts = pts[..., :2] / pts[..., 2:]
    d2 = pts[2:] - 2 * pts[1:-1] + pts[:-2]
    return float(np.sqrt((d2**2).sum(-1).mean()))


@pytest.fixture(scope="module")
def shaky():
    return make_shaky_video(height=48, width=64, num_frames=50, shift_jitter=1.5, rng=4)


def _inside(update, width, height, ratio):
    c = np.c_[crop_window(width, height, ratio), np.ones(4)] @ update.T
    xy = c[:, :2] / c[:, 2:]
    return (
        (xy >= -1e-4).all()
        and (xy[:, 0] <= width + 1e-4).all()
        and (xy[:, 1] <= height + 1e-4).all()
    )


def test_cumulative_path_inverts_the_motions(shaky):
    path = cumulative_path(shaky.motions)
    expected = np.linalg.solve(shaky.cameras[0], shaky.cameras)
    np.testing.assert_allclose(path, expected / expected[:, 2:, 2:], atol=1e-9)


@pytest.mark.parametrize("model", ["similarity", "affine", "translation"])
def test_l1_path_removes_jitter_inside_the_crop(shaky, model):
    w, h = 640, 480  # the jitter is small against this frame, the crop keeps room
    if model == "translation":  # translations cannot undo rotation jitter
        shaky = make_shaky_video(
            height=48, width=64, num_frames=50, shift_jitter=1.5, rotation_jitter=0.0, rng=4
        )
    updates = l1_optimal_updates(shaky.motions, w, h, crop_ratio=0.9, model=model)
    path = cumulative_path(shaky.motions)
    assert _corner_jerk(path @ updates, w, h) < 0.1 * _corner_jerk(path, w, h)
    assert all(_inside(b, w, h, 0.9) for b in updates)
    a, bb, c, d = updates[:, 0, 0], updates[:, 0, 1], updates[:, 1, 0], updates[:, 1, 1]
    assert (a >= 0.9 - 1e-7).all() and (a <= 1.1 + 1e-7).all()
    assert (np.abs(bb + c) <= 0.05 + 1e-7).all() and (np.abs(a - d) <= 0.1 + 1e-7).all()
    if model == "similarity":
        np.testing.assert_allclose(a, d, atol=1e-7)
        np.testing.assert_allclose(bb, -c, atol=1e-7)
    if model == "translation":
        np.testing.assert_allclose(updates[:, :2, :2], np.broadcast_to(np.eye(2), (50, 2, 2)))


def _l1_objective(motions, updates):
    """The LP's objective, recomputed from the matrices (Grundmann et al. eq. 6-8)."""

    def params(m):
        return np.stack(
            [m[..., 0, 2], m[..., 1, 2], m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1]], -1
        )

    r1 = params(motions[1:] @ updates[1:]) - params(updates[:-1])
    r2, c = np.diff(r1, axis=0), np.array([1, 1, 100, 100, 100, 100.0])
    r3 = np.diff(r2, axis=0)
    return sum(w * (np.abs(r) @ c).sum() for w, r in ((10, r1), (1, r2), (100, r3)))


def test_l1_path_is_optimal_and_keeps_fixed_updates(shaky):
    w, h = 640, 480
    f = shaky.motions
    updates = l1_optimal_updates(f, w, h)
    best = _l1_objective(f, updates)
    eye = np.broadcast_to(np.eye(3), f.shape)
    assert best < 0.2 * _l1_objective(f, eye)
    # no feasible perturbation of the solution does better
    rng = np.random.default_rng(0)
    for _ in range(20):
        trial = updates.copy()
        trial[:, :2, 2] += rng.normal(0, 0.3, (len(f), 2))
        if all(_inside(b, w, h, 0.9) for b in trial):
            assert _l1_objective(f, trial) >= best - 1e-6
    fixed = np.tile(np.array([[1.0, 0, 3.0], [0, 1.0, -2.0], [0, 0, 1.0]]), (3, 1, 1))
    updates = l1_optimal_updates(f, w, h, fixed=fixed)
    np.testing.assert_allclose(updates[:3], fixed, atol=1e-9)


def test_gaussian_updates_and_crop_limit(shaky):
    w, h = shaky.width, shaky.height
    path = cumulative_path(shaky.motions)
    updates = gaussian_path_updates(path, sigma=4.0)
    inner = slice(12, -12)  # away from the ends, where the window is padded
    smoothed = path @ updates
    assert _corner_jerk(smoothed[inner], w, h) < 0.3 * _corner_jerk(path[inner], w, h)
    one = gaussian_path_updates(path, sigma=4.0, centre=20)
    np.testing.assert_allclose(one, updates[20], atol=1e-9)
    for b in updates:
        limited = limit_to_crop(b, crop_window(w, h, 0.8), w, h)
        assert _inside(limited, w, h, 0.8)
    # a linear path is left alone by a symmetric kernel
    lin = np.tile(np.eye(3), (30, 1, 1))
    lin[:, 0, 2] = np.arange(30) * 1.5
    np.testing.assert_allclose(
        gaussian_path_updates(lin, sigma=3.0)[10:20],
        np.broadcast_to(np.eye(3), (10, 3, 3)),
        atol=1e-9,
    )


def test_path_errors():
    with pytest.raises(ValueError, match="path model"):
        l1_optimal_updates(np.tile(np.eye(3), (4, 1, 1)), 10, 10, model="projective")
    with pytest.raises(ValueError, match="sigma"):
        gaussian_path_updates(np.tile(np.eye(3), (4, 1, 1)), sigma=0)
