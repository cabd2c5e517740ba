"""Tests of the robust variational flow (Classic+NL after Sun et al.) and its kernels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg
from scipy import ndimage

from motion4d.flow._variational_numba import _irls_sor, _rof_dual, _weighted_median_flow
from motion4d.flow.median import (
    median_filter_flow,
    occlusion_likelihood,
    weighted_median_filter_flow,
)
from motion4d.flow.structure_texture import structure_texture
from motion4d.flow.variational import (
    FAST_PARAMS,
    VariationalFlowParams,
    flow_fast,
    flow_variational,
)
from motion4d.synth import Layer, make_layered_sequence

# a cheaper configuration for the synthetic tests (same energy, fewer iterations)
QUICK = VariationalFlowParams(num_warps=3, gnc_stages=2)


def _epe(flow, gt, border=0):
    err = np.sqrt(((flow - gt) ** 2).sum(axis=2))
    if border:
        err = err[border:-border, border:-border]
    return float(err.mean())


def _pair(velocity=(0.0, 0.0), rotation=0.0, zoom=1.0, height=64, width=80, seed=3):
    layer = Layer(
        "full",
        (width / 2, height / 2),
        (1.0, 1.0),
        velocity=velocity,
        rotation=rotation,
        zoom=zoom,
        texture_seed=seed,
    )
    seq = make_layered_sequence(
        height=height, width=width, num_frames=2, layers=[layer], color=False, rng=seed
    )
    return seq.frames[0], seq.frames[1], seq.flows[0]


# ------------------------------------------------------------------ invariants and quality
@pytest.mark.parametrize("fn", [flow_variational, flow_fast])
def test_identical_frames_give_zero_flow(fn):
    a, _, _ = _pair()
    flow = fn(a, a.copy())
    assert flow.shape == (*a.shape, 2)
    assert flow.dtype == np.float32
    assert np.abs(flow).max() < 1e-5


def test_translation_subpixel():
    a, b, gt = _pair(velocity=(1.6, -0.7))
    flow = flow_variational(a, b, params=QUICK)
    assert _epe(flow, gt, border=4) < 0.05


def test_large_translation_needs_pyramid():
    a, b, gt = _pair(velocity=(6.3, 4.2), height=96, width=128)
    flow = flow_variational(a, b, params=QUICK)
    assert _epe(flow, gt, border=10) < 0.1


def test_affine_motion():
    a, b, gt = _pair(velocity=(0.8, 0.5), rotation=2.0, zoom=1.02, height=80, width=96)
    flow = flow_variational(a, b, params=QUICK)
    assert _epe(flow, gt, border=6) < 0.1


def test_fast_translation():
    a, b, gt = _pair(velocity=(2.3, -1.1), height=96, width=128)
    flow = flow_fast(a, b)
    assert _epe(flow, gt, border=8) < 0.15


def test_layered_scene_with_occlusions():
    seq = make_layered_sequence(height=96, width=128, num_frames=2, color=True, rng=5)
    flow = flow_variational(seq.frames[0], seq.frames[1], params=QUICK)
    zero = _epe(np.zeros_like(flow), seq.flows[0])
    err = _epe(flow, seq.flows[0])
    assert err < 0.5
    assert err < 0.25 * zero


def test_color_and_uint8_inputs_agree():
    a, b, _ = _pair(velocity=(1.0, 0.5))
    f_float = flow_fast(a, b)
    f_u8 = flow_fast(np.round(a * 255).astype(np.uint8), np.round(b * 255).astype(np.uint8))
    assert np.abs(f_float - f_u8).mean() < 0.05


def test_inputs_not_modified():
    a, b, _ = _pair(velocity=(1.0, 0.5))
    a0, b0 = a.copy(), b.copy()
    flow_fast(a, b)
    np.testing.assert_array_equal(a, a0)
    np.testing.assert_array_equal(b, b0)


def test_middlebury_rubberwhale(middlebury):
    from motion4d.io import read_flo, read_image

    seq = middlebury / "RubberWhale"
    a = read_image(seq / "frame10.png", gray=True)
    b = read_image(seq / "frame11.png", gray=True)
    gt = read_flo(seq / "flow10.flo")
    known = np.isfinite(gt).all(axis=2) & (np.abs(gt) < 1e9).all(axis=2)
    err = np.sqrt(((flow_variational(a, b) - gt) ** 2).sum(axis=2))[known].mean()
    assert err < 0.15  # measured 0.08 (zero flow: 1.26)
    err_fast = np.sqrt(((flow_fast(a, b) - gt) ** 2).sum(axis=2))[known].mean()
    assert err_fast < 0.3


# ------------------------------------------------------------------ validation
def test_rejects_mismatched_sizes():
    with pytest.raises(ValueError, match="image1"):
        flow_variational(np.zeros((20, 20)), np.zeros((20, 21)))


def test_rejects_nan_pixels():
    a = np.zeros((20, 20))
    a[3, 4] = np.nan
    with pytest.raises(ValueError, match="image0"):
        flow_variational(a, np.zeros((20, 20)))


def test_rejects_tiny_and_non_numeric_images():
    with pytest.raises(ValueError, match="image0"):
        flow_fast(np.zeros((1, 1)), np.zeros((1, 1)))
    with pytest.raises(TypeError, match="image0"):
        flow_fast(np.array([["a", "b"], ["c", "d"]]), np.zeros((2, 2)))


def test_rejects_bad_params():
    with pytest.raises(TypeError, match="params"):
        flow_variational(np.zeros((8, 8)), np.zeros((8, 8)), params={"smoothness": 1})
    with pytest.raises(ValueError, match="smoothness"):
        VariationalFlowParams(smoothness=-1.0)
    with pytest.raises(ValueError, match="num_warps"):
        VariationalFlowParams(num_warps=0)
    with pytest.raises(ValueError, match="interpolation"):
        VariationalFlowParams(interpolation="nearest")
    with pytest.raises(ValueError, match="median_size"):
        VariationalFlowParams(median_size=4)
    with pytest.raises(ValueError, match="pyramid_scale"):
        dataclasses.replace(FAST_PARAMS, pyramid_scale=1.0)


def test_small_images_work():
    rng = np.random.default_rng(0)
    a = rng.random((5, 7)).astype(np.float32)
    flow = flow_variational(a, np.roll(a, 1, axis=1))
    assert flow.shape == (5, 7, 2)
    assert np.isfinite(flow).all()


# ------------------------------------------------------------------ kernels vs references
def _reference_irls_system(ix, iy, it, u0, v0, lam, alpha, eps, a):
    """The IRLS normal equations at zero increment, as a sparse matrix (slow, readable)."""
    h, w = ix.shape
    n = h * w

    def weight(r):
        return alpha * 2.0 + (1 - alpha) * 2.0 * a * (r * r + eps * eps) ** (a - 1.0)

    wd = weight(it)
    idx = np.arange(n).reshape(h, w)
    rows, cols, vals = [], [], []
    rhs = np.zeros(2 * n)
    diag = np.zeros(2 * n)
    for comp, field in ((0, u0), (1, v0)):
        for dy, dx in ((0, 1), (1, 0)):
            p = idx[: h - dy, : w - dx].ravel()
            q = idx[dy:, dx:].ravel()
            d = (field[dy:, dx:] - field[: h - dy, : w - dx]).ravel()
            c = lam * weight(d)
            off = comp * n
            for s, t in ((p, q), (q, p)):
                rows += list(s + off)
                cols += list(t + off)
                vals += list(-c)
                np.add.at(diag, s + off, c)
                np.add.at(rhs, s + off, c * (field.ravel()[t] - field.ravel()[s]))
    gx, gy, gt, wdf = ix.ravel(), iy.ravel(), it.ravel(), wd.ravel()
    diag[:n] += wdf * gx * gx
    diag[n:] += wdf * gy * gy
    rows += list(range(n)) + list(range(n, 2 * n))
    cols += list(range(n, 2 * n)) + list(range(n))
    vals += list(wdf * gx * gy) * 2
    rows += list(range(2 * n))
    cols += list(range(2 * n))
    vals += list(diag)
    rhs[:n] -= wdf * gx * gt
    rhs[n:] -= wdf * gy * gt
    mat = scipy.sparse.csr_matrix((vals, (rows, cols)), shape=(2 * n, 2 * n))
    return mat, rhs


def _reference_match_terms(u0, v0, mu, mv, mw, eps):
    """Diagonal and right-hand side of the matching term sum mw sqrt(|w - m|^2 + eps^2)."""
    wm = (mw / np.sqrt((u0 - mu) ** 2 + (v0 - mv) ** 2 + eps * eps)).ravel()
    diag = np.concatenate([wm, wm])
    rhs = np.concatenate([wm * (mu - u0).ravel(), wm * (mv - v0).ravel()])
    return scipy.sparse.diags(diag), rhs


@pytest.mark.parametrize("shape", [(9, 11), (8, 10)])
@pytest.mark.parametrize("alpha", [1.0, 0.5, 0.0])
def test_irls_sor_matches_direct_solve(alpha, shape):
    rng = np.random.default_rng(1)
    h, w = shape
    ix, iy, it = (rng.normal(0, 20, (h, w)).astype(np.float32) for _ in range(3))
    u0, v0 = (rng.normal(0, 0.3, (h, w)).astype(np.float32) for _ in range(2))
    du = np.zeros((h, w), np.float32)
    dv = np.zeros((h, w), np.float32)
    lam, eps, a = 3.0, 1e-3, 0.45
    none = np.zeros((1, 1), np.float32)
    _irls_sor(ix, iy, it, u0, v0, du, dv, lam, alpha, eps, a, 1, 3000, 1.5, none, none, none, 0.5)
    mat, rhs = _reference_irls_system(
        ix.astype(float), iy.astype(float), it.astype(float), u0.astype(float),
        v0.astype(float), lam, alpha, eps, a,
    )  # fmt: skip
    ref = scipy.sparse.linalg.spsolve(mat.tocsc(), rhs)
    n = h * w
    np.testing.assert_allclose(du.ravel(), ref[:n], atol=2e-3, rtol=1e-3)
    np.testing.assert_allclose(dv.ravel(), ref[n:], atol=2e-3, rtol=1e-3)


def _reference_red_black_sor(ix, iy, it, u0, v0, lam, alpha, eps, a, num_sor, omega):
    """`num_sor` red-black 2 x 2 block SOR sweeps from (u0, v0), weights frozen there."""
    h, w = ix.shape

    def weight(r2):
        return alpha * 2.0 + (1 - alpha) * 2.0 * a * (r2 + eps * eps) ** (a - 1.0)

    uu, vv = u0.astype(float), v0.astype(float)
    eu = np.zeros((h, w + 1))  # eu[y, x + 1]: edge (y, x) - (y, x + 1); 0 off the grid
    ev = np.zeros((h, w + 1))
    su = np.zeros((h + 1, w))  # su[y + 1, x]: edge (y, x) - (y + 1, x)
    sv = np.zeros((h + 1, w))
    eu[:, 1:w] = lam * weight(np.diff(uu, axis=1) ** 2)
    ev[:, 1:w] = lam * weight(np.diff(vv, axis=1) ** 2)
    su[1:h, :] = lam * weight(np.diff(uu, axis=0) ** 2)
    sv[1:h, :] = lam * weight(np.diff(vv, axis=0) ** 2)
    wd = weight(it.astype(float) ** 2)  # the residual at zero increment is It
    itp = it - ix * u0 - iy * v0
    for _ in range(num_sor):
        for colour in (0, 1):
            for y in range(h):
                for x in range(w):
                    if (x + y) % 2 != colour:
                        continue
                    nb = [(y, x - 1, eu[y, x], ev[y, x]), (y, x + 1, eu[y, x + 1], ev[y, x + 1])]
                    nb += [(y - 1, x, su[y, x], sv[y, x]), (y + 1, x, su[y + 1, x], sv[y + 1, x])]
                    nb = [(q, r, cu, cv) for q, r, cu, cv in nb if 0 <= q < h and 0 <= r < w]
                    gx, gy = float(ix[y, x]), float(iy[y, x])
                    a11 = wd[y, x] * gx * gx + sum(cu for _, _, cu, _ in nb)
                    a22 = wd[y, x] * gy * gy + sum(cv for _, _, _, cv in nb)
                    a12 = wd[y, x] * gx * gy
                    b1 = -wd[y, x] * gx * itp[y, x] + sum(cu * uu[q, r] for q, r, cu, _ in nb)
                    b2 = -wd[y, x] * gy * itp[y, x] + sum(cv * vv[q, r] for q, r, _, cv in nb)
                    det = a11 * a22 - a12 * a12
                    uu[y, x] += omega * ((a22 * b1 - a12 * b2) / det - uu[y, x])
                    vv[y, x] += omega * ((a11 * b2 - a12 * b1) / det - vv[y, x])
    return uu - u0, vv - v0


@pytest.mark.parametrize("shape", [(7, 9), (6, 8), (5, 10), (8, 7)])
def test_irls_sor_sweeps_match_reference_red_black_sor(shape):
    # the kernel sweeps colour-compacted arrays: its iterates must be those of the
    # plain red-black block SOR for odd and even sizes alike
    rng = np.random.default_rng(sum(shape))
    h, w = shape
    ix, iy, it = (rng.normal(0, 20, (h, w)).astype(np.float32) for _ in range(3))
    u0, v0 = (rng.normal(0, 0.3, (h, w)).astype(np.float32) for _ in range(2))
    du = np.zeros((h, w), np.float32)
    dv = np.zeros((h, w), np.float32)
    none = np.zeros((1, 1), np.float32)
    _irls_sor(ix, iy, it, u0, v0, du, dv, 3.0, 0.5, 1e-3, 0.45, 1, 4, 1.9, none, none, none, 0.5)
    ref_u, ref_v = _reference_red_black_sor(ix, iy, it, u0, v0, 3.0, 0.5, 1e-3, 0.45, 4, 1.9)
    scale = max(np.abs(ref_u).max(), np.abs(ref_v).max())
    np.testing.assert_allclose(du, ref_u, atol=1e-5 * scale, rtol=1e-4)
    np.testing.assert_allclose(dv, ref_v, atol=1e-5 * scale, rtol=1e-4)


def test_irls_sor_with_matching_term_matches_direct_solve():
    rng = np.random.default_rng(7)
    h, w = 9, 11
    ix, iy, it = (rng.normal(0, 20, (h, w)).astype(np.float32) for _ in range(3))
    u0, v0 = (rng.normal(0, 0.3, (h, w)).astype(np.float32) for _ in range(2))
    mu, mv = (rng.normal(0, 5.0, (h, w)).astype(np.float32) for _ in range(2))
    mw = np.where(rng.random((h, w)) < 0.4, 3000.0, 0.0).astype(np.float32)
    du = np.zeros((h, w), np.float32)
    dv = np.zeros((h, w), np.float32)
    lam, eps, a, meps = 3.0, 1e-3, 0.45, 0.5
    _irls_sor(ix, iy, it, u0, v0, du, dv, lam, 1.0, eps, a, 1, 3000, 1.5, mu, mv, mw, meps)
    f64 = [x.astype(float) for x in (ix, iy, it, u0, v0)]
    mat, rhs = _reference_irls_system(*f64, lam, 1.0, eps, a)
    mmat, mrhs = _reference_match_terms(*f64[3:], mu, mv, mw.astype(float), meps)
    ref = scipy.sparse.linalg.spsolve((mat + mmat).tocsc(), rhs + mrhs)
    n = h * w
    np.testing.assert_allclose(du.ravel(), ref[:n], atol=2e-3, rtol=1e-3)
    np.testing.assert_allclose(dv.ravel(), ref[n:], atol=2e-3, rtol=1e-3)
    # the term pulls: with it the flow ends nearer the matches where they are weighted
    free_u = np.zeros((h, w), np.float32)
    free_v = np.zeros((h, w), np.float32)
    none = np.zeros((1, 1), np.float32)
    args = (ix, iy, it, u0, v0, free_u, free_v, lam, 1.0, eps, a, 1, 3000, 1.5)
    _irls_sor(*args, none, none, none, meps)
    on = mw > 0
    pulled = np.hypot(u0 + du - mu, v0 + dv - mv)[on].mean()
    free = np.hypot(u0 + free_u - mu, v0 + free_v - mv)[on].mean()
    assert pulled < 0.5 * free


def _reference_rof(image, theta, num_iter):
    """Projected dual gradient for ROF in plain numpy."""
    px = np.zeros_like(image, dtype=np.float64)
    py = np.zeros_like(px)

    def div(px, py):
        d = px.copy()
        d[:, 1:] -= px[:, :-1]
        d += py
        d[1:, :] -= py[:-1, :]
        return d

    for _ in range(num_iter):
        g = image + theta * div(px, py)
        gx = np.zeros_like(g)
        gy = np.zeros_like(g)
        gx[:, :-1] = g[:, 1:] - g[:, :-1]
        gy[:-1, :] = g[1:, :] - g[:-1, :]
        qx = px + gx / (4 * theta)
        qy = py + gy / (4 * theta)
        norm = np.maximum(1.0, np.hypot(qx, qy))
        px, py = qx / norm, qy / norm
        px[:, -1] = 0
        py[-1, :] = 0
    return image + theta * div(px, py)


@pytest.mark.parametrize("shape", [(13, 17), (12, 16), (1, 9), (9, 1)])
def test_rof_kernel_matches_reference(shape):
    # the kernel treats the first / last rows and columns apart: odd, even and thin sizes
    rng = np.random.default_rng(2)
    img = rng.uniform(-1, 1, shape).astype(np.float32)
    out = _rof_dual(img, 0.125, 25)
    np.testing.assert_allclose(out, _reference_rof(img.astype(float), 0.125, 25), atol=1e-4)


def test_structure_texture_properties():
    a, _, _ = _pair()
    tex, struct = structure_texture(a, num_iter=30)
    assert tex.dtype == np.float32
    assert struct.shape == a.shape
    # structure is smoother than the image: less total variation
    scaled = 2 * (a - a.min()) / (a.max() - a.min()) - 1
    tv = np.abs(np.diff(scaled, axis=1)).sum()
    assert np.abs(np.diff(struct, axis=1)).sum() < 0.9 * tv
    np.testing.assert_allclose(tex, scaled - 0.95 * struct, atol=1e-5)
    with pytest.raises(ValueError, match="alpha"):
        structure_texture(a, alpha=2.0)
    with pytest.raises(ValueError, match="gray"):
        structure_texture(np.zeros((8, 8, 3)))


def _reference_weighted_median(flow, guide, occ, mask, radius, ss, si):
    out = flow.copy()
    h, w, _ = flow.shape
    for y, x in zip(*np.nonzero(mask), strict=True):
        y0, y1 = max(0, y - radius), min(h, y + radius + 1)
        x0, x1 = max(0, x - radius), min(w, x + radius + 1)
        yy, xx = np.mgrid[y0:y1, x0:x1]
        wts = np.exp(
            -((yy - y) ** 2 + (xx - x) ** 2) / (2 * ss**2)
            - (guide[y0:y1, x0:x1] - guide[y, x]) ** 2 / (2 * si**2)
        ) * (occ[y0:y1, x0:x1] / occ[y, x])
        for c in range(2):
            vals = flow[y0:y1, x0:x1, c].ravel()
            order = np.argsort(vals, kind="stable")
            cum = np.cumsum(wts.ravel()[order])
            out[y, x, c] = vals[order][np.searchsorted(cum, 0.5 * cum[-1])]
    return out


@pytest.mark.parametrize("ties", [False, True])
def test_weighted_median_kernel_matches_reference(ties):
    rng = np.random.default_rng(4)
    flow = rng.normal(0, 1, (12, 14, 2)).astype(np.float32)
    if ties:  # few distinct values: the quickselect's equal-to-pivot band is exercised
        flow = np.round(flow * 2.0) / np.float32(2.0)
    guide = rng.integers(0, 256, (12, 14)).astype(np.float32)  # exact in the weight table
    occ = rng.uniform(0.1, 1, (12, 14)).astype(np.float32)
    mask = rng.random((12, 14)) < 0.5
    got = _weighted_median_flow(flow, guide, occ, mask, 3, 7.0, 30.0)
    ref = _reference_weighted_median(flow, guide, occ, mask, 3, 7.0, 30.0)
    np.testing.assert_allclose(got, ref, atol=1e-6)


def test_median_filters_remove_outliers_and_keep_edges():
    flow = np.zeros((30, 30, 2), np.float32)
    flow[:, 15:, 0] = 2.0  # a motion boundary
    noisy = flow.copy()
    noisy[7, 7] = (9.0, -9.0)  # an isolated outlier
    plain = median_filter_flow(noisy)
    np.testing.assert_array_equal(plain, flow)
    np.testing.assert_allclose(
        plain[..., 0], ndimage.median_filter(noisy[..., 0], size=5, mode="nearest")
    )
    guide = np.where(np.arange(30)[None, :] >= 15, 200.0, 50.0) * np.ones((30, 1))
    occ = occlusion_likelihood(flow, np.zeros((30, 30), np.float32))
    assert occ.shape == (30, 30) and (occ > 0).all() and (occ <= 1).all()
    weighted = weighted_median_filter_flow(noisy, guide.astype(np.float32), occlusion=occ)
    np.testing.assert_array_equal(weighted, flow)
    with pytest.raises(ValueError, match="size"):
        median_filter_flow(flow, size=4)
    with pytest.raises(ValueError, match="guide"):
        weighted_median_filter_flow(flow, np.zeros((3, 3)))


def test_registered_first_as_default():
    from motion4d.flow import METHODS, estimate_flow

    assert list(METHODS)[:2] == ["variational", "fast"]
    a, b, _ = _pair(velocity=(1.0, 0.0), height=24, width=32)
    np.testing.assert_array_equal(estimate_flow(a, b), flow_variational(a, b))
