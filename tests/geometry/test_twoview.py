import numpy as np
import pytest

from motion4d.geometry import (
    FundamentalModel,
    decompose_essential,
    estimate_essential,
    estimate_fundamental,
    intrinsics_matrix,
    project,
    recover_pose,
    skew,
    so3_exp,
    triangulate_dlt,
    triangulate_midpoint,
)
from motion4d.types import Camera


def two_view_scene(n=200, seed=0, noise=0.0, outliers=0.0):
    rng = np.random.default_rng(seed)
    K = intrinsics_matrix(600.0, 600.0, 320.0, 240.0)
    cam0 = Camera(K, np.eye(3), np.zeros(3), 640, 480)
    R = so3_exp([0.05, -0.15, 0.03])
    t = np.array([-0.8, 0.1, 0.05])
    cam1 = Camera(K, R, t, 640, 480)
    X = rng.uniform([-2, -1.5, 4], [2, 1.5, 9], (n, 3))
    x0 = project(cam0, X)[0]
    x1 = project(cam1, X)[0]
    y0 = x0 + rng.normal(0, noise, x0.shape) * (noise > 0)
    y1 = x1 + rng.normal(0, noise, x1.shape) * (noise > 0)
    is_in = np.ones(n, dtype=bool)
    k = int(outliers * n)
    if k:
        out = rng.choice(n, k, replace=False)
        y1[out] = rng.uniform(0, [640, 480], (k, 2))
        is_in[out] = False
    return cam0, cam1, X, y0, y1, is_in


def true_fundamental(cam0, cam1):
    e = skew(cam1.t) @ cam1.R
    f = np.linalg.inv(cam1.K).T @ e @ np.linalg.inv(cam0.K)
    return f / np.linalg.norm(f)


def same_up_to_sign(a, b, atol):
    return min(np.abs(a - b).max(), np.abs(a + b).max()) < atol


def test_eight_point_noiseless_exact():
    cam0, cam1, _, x0, x1, _ = two_view_scene()
    f = FundamentalModel.estimate(x0, x1)
    assert f, f.message
    assert same_up_to_sign(f.matrix, true_fundamental(cam0, cam1), 1e-9)
    assert f.residuals(x0, x1).max() < 1e-8
    assert abs(np.linalg.det(f.matrix)) < 1e-15
    lines = f.epipolar_lines(x0)
    assert np.abs(np.sum(lines * np.column_stack([x1, np.ones(len(x1))]), 1)).max() < 1e-8


def test_sampson_kernel_matches_reference():
    cam0, cam1, _, x0, x1, _ = two_view_scene(noise=1.0)
    mats = np.stack([true_fundamental(cam0, cam1), np.eye(3)[[1, 0, 2]] * [1, -1, 0]])
    np.testing.assert_allclose(
        FundamentalModel.residuals_batch(mats, x0, x1),
        FundamentalModel._residuals_reference(mats, x0, x1),
        rtol=1e-10,
    )


def test_fundamental_ransac_with_outliers():
    cam0, cam1, _, x0, x1, is_in = two_view_scene(noise=0.5, outliers=0.3, seed=1)
    for robust in ("ransac", "lo-ransac"):
        res = estimate_fundamental(x0, x1, robust=robust, threshold=1.5, rng=0)
        assert res, res.message
        assert (res.inliers & is_in).sum() / is_in.sum() > 0.95
        assert (res.inliers & ~is_in).sum() <= 0.03 * is_in.sum()
    plain = estimate_fundamental(x0[is_in], x1[is_in], robust="none", threshold=1.5)
    assert plain and plain.inliers.mean() > 0.95
    with pytest.raises(ValueError, match="robust"):
        estimate_fundamental(x0, x1, robust="magsac")


def test_planar_scene_is_degenerate_for_eight_point():
    rng = np.random.default_rng(2)
    x0 = rng.uniform(0, 640, (30, 2))
    x1 = x0 * 1.1 + [5.0, -3.0]  # a homography: a planar scene
    f = FundamentalModel.estimate(x0, x1)
    assert not f and "undetermined" in f.message
    with pytest.raises(ValueError, match="at least 8"):
        FundamentalModel.estimate(x0[:7], x1[:7])


@pytest.mark.parametrize(
    "method,robust", [("8point", "lo-ransac"), ("8point", "none"), ("5point", "ransac")]
)
def test_essential_and_pose(method, robust):
    cam0, cam1, _, x0, x1, _ = two_view_scene(seed=3, noise=0.2)
    res = estimate_essential(x0, x1, cam0.K, method=method, robust=robust, threshold=1.0, rng=0)
    assert res, res.message
    # OpenCV's five-point RANSAC returns its best minimal solution, unrefined
    tol = 3e-2 if method == "5point" else 5e-3
    np.testing.assert_allclose(res.pose.R, cam1.R, atol=tol)
    np.testing.assert_allclose(res.pose.t, cam1.t / np.linalg.norm(cam1.t), atol=2 * tol)
    sv = np.linalg.svd(res.E, compute_uv=False)
    assert sv[0] == pytest.approx(sv[1]) and sv[2] < 1e-12


def test_decompose_essential_candidates():
    cam0, cam1, X, x0, x1, _ = two_view_scene(seed=4)
    e = skew(cam1.t) @ cam1.R
    cands = decompose_essential(e)
    assert len(cands) == 4
    assert any(np.abs(r - cam1.R).max() < 1e-10 for r, _ in cands)
    n0 = (np.column_stack([x0, np.ones(len(x0))]) @ np.linalg.inv(cam0.K).T)[:, :2]
    n1 = (np.column_stack([x1, np.ones(len(x1))]) @ np.linalg.inv(cam1.K).T)[:, :2]
    pose, front = recover_pose(e, n0, n1)
    np.testing.assert_allclose(pose.R, cam1.R, atol=1e-10)
    assert front.all()


def test_triangulation_exact():
    cam0, cam1, X, x0, x1, _ = two_view_scene(seed=5)
    np.testing.assert_allclose(triangulate_dlt([cam0, cam1], np.stack([x0, x1])), X, atol=1e-9)
    np.testing.assert_allclose(triangulate_midpoint(cam0, cam1, x0, x1), X, atol=1e-9)
    p = [cam0.projection_matrix(), cam1.projection_matrix(), cam1.projection_matrix()]
    np.testing.assert_allclose(triangulate_dlt(p, np.stack([x0, x1, x1])), X, atol=1e-9)
    with pytest.raises(ValueError, match="points must have shape"):
        triangulate_dlt([cam0, cam1], x0)
    with pytest.raises(ValueError, match="at least 2"):
        triangulate_dlt([cam0], x0[None])


def test_triangulation_with_noise_and_parallel_rays():
    cam0, cam1, X, x0, x1, _ = two_view_scene(seed=6, noise=0.3)
    for est in (
        triangulate_dlt([cam0, cam1], np.stack([x0, x1])),
        triangulate_midpoint(cam0, cam1, x0, x1),
    ):
        assert np.median(np.linalg.norm(est - X, axis=1)) < 0.1
    same = triangulate_midpoint(cam0, cam0, x0[:3], x0[:3])
    assert np.isnan(same).all()


def test_eight_point_subset_fits_match_estimate():
    _, _, _, x0, x1, _ = two_view_scene(n=120, seed=8, noise=0.5)
    prepared = FundamentalModel.subset_fitter(x0, x1)
    rows = np.stack([np.arange(0, 120, 2), np.arange(1, 120, 2), np.full(60, 5)])
    mats, ok = prepared.fit_batch(rows)
    np.testing.assert_array_equal(ok, [True, True, False])  # a repeated point: degenerate
    assert not prepared.fit(rows[2])
    for j in range(2):
        one = prepared.fit(rows[j]).matrix
        f = mats[j] / np.linalg.norm(mats[j])
        g = one / np.linalg.norm(one)
        np.testing.assert_allclose(f * np.sign(np.sum(f * g)), g, atol=1e-9)
        assert np.linalg.svd(f, compute_uv=False)[2] < 1e-12  # rank 2
        # the fit of half the points explains the other half within the noise
        assert FundamentalModel.residuals_batch(f, x0, x1).mean() < 1.0
