import numpy as np
import pytest
from geometry_testdata import true_matrix

from motion4d.geometry import (
    MODELS,
    AffineModel,
    EuclideanModel,
    FailedEstimation,
    HomographyModel,
    SimilarityModel,
    TranslationModel,
    get_model,
)


def correspondences(cls, n=60, seed=0, noise=0.0):
    rng = np.random.default_rng(seed)
    m = cls(true_matrix(cls, rng))
    src = rng.uniform(0, 640, (n, 2))
    dst = m.apply(src) + rng.normal(0, noise, (n, 2)) * (noise > 0)
    return m, src, dst


def test_noiseless_estimate_is_exact(model_class):
    for seed in range(5):
        truth, src, dst = correspondences(model_class, seed=seed)
        est = model_class.estimate(src, dst)
        assert est, est.message
        assert est.message == ""
        np.testing.assert_allclose(est.matrix, truth.matrix, atol=1e-9, rtol=0)
        assert est.residuals(src, dst).max() < 1e-9


def test_minimal_sample_is_exact(model_class):
    truth, src, dst = correspondences(model_class, n=model_class.min_samples, seed=1)
    est = model_class.estimate(src, dst)
    np.testing.assert_allclose(est.matrix, truth.matrix, atol=1e-9)
    mats, ok = model_class.fit_minimal_batch(src[None], dst[None])
    assert ok[0]
    np.testing.assert_allclose(mats[0], truth.matrix, atol=1e-9)


def test_inverse_and_compose(model_class):
    rng = np.random.default_rng(3)
    a = model_class(true_matrix(model_class, rng))
    b = model_class(true_matrix(model_class, rng))
    p = rng.uniform(0, 500, (10, 2))
    np.testing.assert_allclose(a.inverse().apply(a.apply(p)), p, atol=1e-9)
    np.testing.assert_allclose(a.inverse().inverse().matrix, a.matrix, atol=1e-12)
    ab = a @ b
    assert type(ab) is model_class
    np.testing.assert_allclose(ab.apply(p), a.apply(b.apply(p)), atol=1e-9)
    assert len(a.params) == model_class.num_params


def test_compose_promotes_to_general_class():
    t = TranslationModel([[1, 0, 5], [0, 1, -2], [0, 0, 1]])
    h = HomographyModel(true_matrix(HomographyModel, np.random.default_rng(0)))
    assert type(t @ h) is HomographyModel and type(h @ t) is HomographyModel
    with pytest.raises(TypeError, match="other"):
        t.compose("x")


def test_structure_checks():
    with pytest.raises(ValueError, match="translation"):
        TranslationModel(np.diag([2.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="rotation"):
        EuclideanModel(np.diag([2.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match="last row"):
        AffineModel([[1, 0, 0], [0, 1, 0], [0.1, 0, 1]])
    with pytest.raises(ValueError, match="invertible"):
        HomographyModel(np.zeros((3, 3)) + np.eye(3) * [1, 1, 0])


def test_numba_residuals_match_reference(model_class):
    truth, src, dst = correspondences(model_class, seed=4, noise=2.0)
    mats = np.stack([truth.matrix, np.eye(3), true_matrix(model_class, np.random.default_rng(9))])
    np.testing.assert_allclose(
        model_class.residuals_batch(mats, src, dst),
        model_class._residuals_reference(mats, src, dst),
        rtol=1e-12,
    )
    # a point mapped to infinity has an infinite residual, never NaN
    h = np.array([[1.0, 0, 0], [0, 1, 0], [-1.0, 0, 1]])
    r = HomographyModel.residuals_batch(h, np.array([[1.0, 0.0]]), np.zeros((1, 2)))
    assert np.isinf(r).all()
    assert np.isinf(HomographyModel(h).apply([[1.0, 0.0]])).all()


def test_read_only_hypotheses_reuse_the_compiled_residual_kernel():
    # a read-only array is another numba type: without the copy the kernel compiles twice
    from motion4d.geometry._kernels import transfer_err

    truth, src, dst = correspondences(HomographyModel, seed=4, noise=2.0)
    mats = np.stack([truth.matrix, np.eye(3)])
    frozen = mats.copy()
    frozen.flags.writeable = False
    np.testing.assert_array_equal(
        HomographyModel.residuals_batch(frozen, src, dst),
        HomographyModel.residuals_batch(mats, src, dst),
    )
    assert all(sig[0].mutable for sig in transfer_err.signatures)


@pytest.mark.parametrize("cls", [AffineModel, HomographyModel])
def test_collinear_points_fail(cls):
    t = np.linspace(0, 100, 10)
    src = np.column_stack([t, 2 * t + 1])
    dst = src + np.array([3.0, 1.0])
    est = cls.estimate(src, dst)
    assert not est
    assert isinstance(est, FailedEstimation)
    assert "collinear" in est.message
    assert "FailedEstimation" in repr(est)


@pytest.mark.parametrize("cls", [EuclideanModel, SimilarityModel, AffineModel, HomographyModel])
def test_repeated_points_fail(cls):
    src = np.tile([[10.0, 20.0]], (cls.min_samples + 2, 1))
    est = cls.estimate(src, src + 1.0)
    assert not est
    assert "identical" in est.message


def test_homography_three_collinear_of_four_fails():
    src = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [0.0, 5.0]])
    dst = src * 2.0
    est = HomographyModel.estimate(src, dst)
    assert not est
    assert "undetermined" in est.message or "collinear" in est.message
    assert not HomographyModel.sample_ok(src[None], dst[None])[0]


def test_collapsed_dst_fails():
    src = np.random.default_rng(0).uniform(0, 100, (10, 2))
    dst = np.column_stack([src[:, 0], np.zeros(10)])
    assert not AffineModel.estimate(src, dst)


def test_weights_ignore_outlier(model_class):
    truth, src, dst = correspondences(model_class, n=20, seed=5)
    dst = dst.copy()
    dst[0] += 50.0
    w = np.ones(20)
    w[0] = 0.0
    est = model_class.estimate(src, dst, weights=w)
    np.testing.assert_allclose(est.matrix, truth.matrix, atol=1e-9)
    with pytest.raises(ValueError, match="weights"):
        model_class.estimate(src, dst, weights=np.ones(3))


def test_bad_input(model_class):
    m = model_class.min_samples
    src = np.random.default_rng(0).uniform(0, 10, (m + 3, 2))
    with pytest.raises(ValueError, match="at least"):
        model_class.estimate(src[: m - 1], src[: m - 1])
    with pytest.raises(ValueError, match="dst"):
        model_class.estimate(src, src[:-1])
    bad = src.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        model_class.estimate(bad, src)
    with pytest.raises(ValueError, match="shape"):
        model_class.estimate(src[:, :1], src)


def test_homography_refine_reduces_transfer_error():
    truth, src, dst = correspondences(HomographyModel, n=200, seed=6, noise=1.5)
    dlt = HomographyModel.estimate(src, dst)
    ref = dlt.refine(src, dst)
    assert np.sum(ref.residuals(src, dst) ** 2) <= np.sum(dlt.residuals(src, dst) ** 2)
    assert np.abs(ref.apply(src) - truth.apply(src)).max() < 1.0


def test_registry():
    assert set(MODELS) == {"translation", "euclidean", "similarity", "affine", "homography"}
    assert get_model("affine") is AffineModel
    with pytest.raises(ValueError, match="unknown motion model 'projective'"):
        get_model("projective")


def _four_point_samples(seed, count, extent):
    """`count` random 4-point samples; the first half mapped by one true homography."""
    rng = np.random.default_rng(seed)
    src = rng.uniform(0, extent, (count, 4, 2))
    dst = rng.uniform(0, extent, (count, 4, 2))
    h = HomographyModel(true_matrix(HomographyModel, rng))
    half = count // 2
    dst[:half] = h.apply(src[:half].reshape(-1, 2)).reshape(half, 4, 2)
    return h, src, dst


def test_homography_minimal_kernel_matches_reference():
    h, src, dst = _four_point_samples(11, 64, 640)
    src[40, 2] = src[40, 0]  # repeated point: degenerate
    fast, ok = HomographyModel.fit_minimal_batch(src, dst)
    ref, ok_ref = HomographyModel._fit_minimal_reference(src, dst)
    assert not ok[40] and not ok_ref[40]
    np.testing.assert_array_equal(ok, ok_ref)
    np.testing.assert_allclose(fast[ok], ref[ok], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(fast[:32], np.broadcast_to(h.matrix, (32, 3, 3)), atol=1e-9)


def test_subset_dlt_matches_estimate():
    from motion4d.geometry.motion_models import _DltMoments

    truth, src, dst = correspondences(HomographyModel, n=100, seed=12, noise=1.0)
    everything = np.ones(100, dtype=bool)
    fast = _DltMoments(src, dst).fit(everything)
    np.testing.assert_allclose(fast.matrix, HomographyModel.estimate(src, dst).matrix, atol=1e-9)
    half = _DltMoments(src, dst).fit(np.arange(50))
    assert np.abs(half.apply(src) - truth.apply(src)).max() < 5.0


def test_subset_fits_match_estimate(model_class):
    truth, src, dst = correspondences(model_class, n=80, seed=13, noise=1.0)
    prepared = model_class.subset_fitter(src, dst)
    pick = np.arange(80) % 3 != 0
    fast = prepared.fit(pick)
    # linear models: the same least squares; homography: the algebraic DLT error
    # depends slightly on the normalisation (all points vs the subset)
    tol = 1e-3 if model_class is HomographyModel else 1e-8
    np.testing.assert_allclose(
        fast.matrix, model_class.estimate(src[pick], dst[pick]).matrix, rtol=tol, atol=tol
    )
    np.testing.assert_allclose(prepared.fit(np.flatnonzero(pick)).matrix, fast.matrix)


def test_every_model_implements_the_ransac_protocol():
    from motion4d.geometry import FundamentalModel, RansacModel, SubsetFitter

    rng = np.random.default_rng(0)
    src = rng.uniform(0, 100, (20, 2))
    for cls in [*(m.function for m in MODELS.values()), FundamentalModel]:
        model = cls.estimate(src, src + rng.normal(0, 0.1, src.shape) + 1.0)
        assert isinstance(model, RansacModel), cls
        assert isinstance(cls.subset_fitter(src, src + 1.0), SubsetFitter), cls
        batch = np.stack([src[: cls.min_samples], src[1 : cls.min_samples + 1]])
        assert cls.sample_ok(batch, batch + 1.0).shape == (2,)


def test_homography_sample_ok_kernel_matches_reference():
    _, src, dst = _four_point_samples(21, 200, 100)
    src[150, 2] = (src[150, 0] + src[150, 1]) / 2  # three collinear points
    src[151, 3] = src[151, 1]  # a repeated point
    fast = HomographyModel.sample_ok(src, dst)
    ref = HomographyModel._sample_ok_reference(src, dst)
    np.testing.assert_array_equal(fast, ref)
    assert fast[:100].all()  # images under one homography keep every orientation
    assert not fast[150] and not fast[151]
    assert 0 < fast[100:].sum() < 100  # random pairs: some mixed orientations


def test_subset_fit_batch_matches_fit(model_class):
    _, src, dst = correspondences(model_class, n=80, seed=14, noise=1.0)
    prepared = model_class.subset_fitter(src, dst)
    rng = np.random.default_rng(3)
    rows = np.stack([rng.choice(80, 12, replace=False) for _ in range(5)])
    rows[4] = rows[4, 0]  # one repeated point: degenerate except for a translation
    mats, ok = prepared.fit_batch(rows)
    assert mats.shape == (5, 3, 3)
    np.testing.assert_array_equal(ok, [True] * 4 + [model_class is TranslationModel])
    for j in range(4):
        one = prepared.fit(rows[j]).matrix
        batch = mats[j] / mats[j, 2, 2]
        np.testing.assert_allclose(batch, one, rtol=1e-9, atol=1e-9)


def test_compiled_hartley_matches_numpy():
    from motion4d.geometry._kernels import hartley_pair
    from motion4d.geometry.motion_models import hartley_normalized

    rng = np.random.default_rng(4)
    src, dst = rng.uniform(0, 640, (50, 2)), rng.normal(300, 40, (50, 2))
    for fast, ref in zip(hartley_pair(src, dst), hartley_normalized(src, dst), strict=True):
        np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-12)


def test_homography_refine_reaches_the_least_squares_optimum():
    from scipy.optimize import least_squares

    truth, src, dst = correspondences(HomographyModel, n=150, seed=7, noise=2.0)
    dlt = HomographyModel.estimate(src, dst)
    ref = dlt.refine(src, dst)

    def residuals(p):
        return (
            HomographyModel.from_trusted(np.append(p, 1.0).reshape(3, 3)).apply(src) - dst
        ).ravel()

    opt = least_squares(residuals, dlt.matrix.ravel()[:8], method="lm", xtol=1e-14, ftol=1e-14)
    best = np.sum(opt.fun**2)
    ours = np.sum(ref.residuals(src, dst) ** 2)
    assert ours <= best * (1 + 1e-6)
    assert np.sum(dlt.residuals(src, dst) ** 2) > best * (1 + 1e-6)  # the DLT is not optimal
