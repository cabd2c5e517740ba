"""Stereo: SGM and block matching, aggregation vs libsgm, rectification, metrics."""

from pathlib import Path

import numpy as np
import pytest

from motion4d.geometry import (
    SGMParams,
    block_matching,
    disparity_errors,
    disparity_to_depth,
    nonoccluded_mask,
    rectify_calibrated,
    rectify_uncalibrated,
    semi_global_matching,
    skew,
    so3_exp,
)
from motion4d.geometry.stereo import matching_cost, sgm_aggregate
from motion4d.types import Camera

STEREO = [
    Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "stereo",
    Path("/work/shared/data/stereo"),
]


def step_pair(seed=0, h=40, w=80):
    """Textured pair: background at disparity 2, a square at disparity 6 (GT known)."""
    rng = np.random.default_rng(seed)
    tex = rng.uniform(0, 255, (h, w + 20)).astype(np.float32)
    fg = rng.uniform(0, 255, (h, w + 20)).astype(np.float32)
    gt = np.full((h, w), 2.0, np.float32)
    gt[10:30, 30:55] = 6.0
    xs = np.arange(w)
    left = np.empty((h, w), np.float32)
    right = np.empty((h, w), np.float32)
    for y in range(h):
        left[y] = np.where(gt[y] == 6, fg[y, xs + 10], tex[y, xs + 10])
    # the right image: background shifted by 2, the square by 6, drawn on top
    for y in range(h):
        right[y] = tex[y, xs + 12]
        if 10 <= y < 30:
            right[y, 24:49] = fg[y, 40:65]
    return left, right, gt


@pytest.mark.parametrize("cost", ["bt", "census"])
def test_sgm_recovers_step(cost):
    left, right, gt = step_pair()
    d = semi_global_matching(left, right, max_disparity=10, params=SGMParams(cost=cost))
    assert np.isfinite(d).all()
    inner = np.zeros_like(gt, bool)
    inner[:, 8:-2] = True
    bad = np.mean(np.abs(d - gt)[inner] > 1)
    assert bad < 0.03


def test_block_matching_marks_occlusions():
    left, right, gt = step_pair(1)
    d = block_matching(left, right, max_disparity=10, window=5)
    ok = np.isfinite(d)
    assert 0.6 < ok.mean() < 1.0  # the left-right check removes the occluded band
    assert np.mean(np.abs(d[ok] - gt[ok]) > 1) < 0.05


def reference_path(cost, p1, p2, dy, dx):
    """Plain-python L_r of one direction (Hirschmuller 2008 eq. 13, constant P2)."""
    h, w, nd = cost.shape
    out = np.zeros_like(cost, dtype=np.float64)
    ys = range(h) if dy >= 0 else range(h - 1, -1, -1)
    for y in ys:
        xs = range(w) if dx >= 0 else range(w - 1, -1, -1)
        for x in xs:
            py, px = y - dy, x - dx
            if not (0 <= py < h and 0 <= px < w):
                out[y, x] = cost[y, x]
                continue
            prev = out[py, px]
            mn = prev.min()
            for d in range(nd):
                cands = [prev[d], mn + p2]
                if d > 0:
                    cands.append(prev[d - 1] + p1)
                if d < nd - 1:
                    cands.append(prev[d + 1] + p1)
                out[y, x, d] = cost[y, x, d] + min(cands) - mn
    return out


def test_aggregation_matches_reference_and_libsgm():
    rng = np.random.default_rng(2)
    cost = rng.uniform(0, 30, (9, 11, 6)).astype(np.float32)
    guide = np.zeros((9, 11), np.float32)
    total = sgm_aggregate(cost, guide, p1=3.0, p2=20.0, adaptive_p2=False)
    dirs = ((0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))
    ref = sum(reference_path(cost, 3.0, 20.0, dy, dx) for dy, dx in dirs)
    np.testing.assert_allclose(total, ref, rtol=1e-5, atol=1e-3)
    c_libsgm = pytest.importorskip("c_libsgm")
    # libsgm wants its own order of the 8 directions (another order gives other sums)
    d = np.array([[0, 1], [1, 0], [1, 1], [1, -1], [0, -1], [-1, 0], [-1, -1], [-1, 1]], np.int32)
    p1 = np.full((9, 11, 8), 3.0, np.float32)
    p2 = np.full((9, 11, 8), 20.0, np.float32)
    out = c_libsgm.sgm_api(cost, p1, p2, d, np.nan, np.ones((9, 11), np.float32), False, False)
    np.testing.assert_allclose(total, out["cv"], rtol=1e-5, atol=1e-3)


def test_census_cost_zero_at_true_shift():
    rng = np.random.default_rng(3)
    right = rng.uniform(0, 255, (12, 30)).astype(np.float32)
    left = np.roll(right, 4, axis=1)
    c = matching_cost(left, right, 8, cost="census")
    assert (c[2:-2, 10:-4].argmin(axis=2) == 4).all()


def test_bad_stereo_input():
    a = np.zeros((10, 20), np.float32)
    with pytest.raises(ValueError, match="size of the left"):
        semi_global_matching(a, np.zeros((10, 21), np.float32), max_disparity=4)
    with pytest.raises(ValueError, match="image width"):
        semi_global_matching(a, a, max_disparity=21)
    with pytest.raises(ValueError, match="non-finite"):
        semi_global_matching(a, np.full((10, 20), np.nan, np.float32), max_disparity=4)
    with pytest.raises(ValueError, match="unknown cost"):
        semi_global_matching(a, a, max_disparity=4, params=SGMParams(cost="sad"))


def make_cameras():
    k1 = np.array([[500, 0, 320], [0, 510, 240], [0, 0, 1.0]])
    k2 = np.array([[520, 0, 330], [0, 500, 250], [0, 0, 1.0]])
    r1, r2 = so3_exp(np.array([0.02, -0.05, 0.01])), so3_exp(np.array([-0.03, 0.04, 0.02]))
    c1, c2 = np.zeros(3), np.array([0.5, 0.05, 0.02])
    cam1, cam2 = Camera(k1, r1, -r1 @ c1, 640, 480), Camera(k2, r2, -r2 @ c2, 640, 480)
    x = np.random.default_rng(0).uniform([-2, -2, 4], [2, 2, 8], (50, 3))
    return cam1, cam2, x


def project(c, x):
    q = (c.K @ (c.R @ x.T + c.t[:, None])).T
    return q[:, :2] / q[:, 2:]


def apply(h, p):
    q = np.c_[p, np.ones(len(p))] @ h.T
    return q[:, :2] / q[:, 2:]


def test_rectify_calibrated_rows_and_depth():
    cam1, cam2, x = make_cameras()
    r = rectify_calibrated(cam1, cam2)
    a, b = apply(r.h_left, project(cam1, x)), apply(r.h_right, project(cam2, x))
    np.testing.assert_allclose(a[:, 1], b[:, 1], atol=1e-8)
    disp = a[:, 0] - b[:, 0]
    assert (disp > 0).all()
    z = (r.camera_left.R @ x.T + r.camera_left.t[:, None])[2]
    depth = disparity_to_depth(disp, focal=r.camera_left.K[0, 0], baseline=r.baseline)
    np.testing.assert_allclose(depth, z, rtol=1e-10)


def test_rectify_uncalibrated_rows():
    cam1, cam2, x = make_cameras()
    p1 = cam1.K @ np.c_[cam1.R, cam1.t]
    p2 = cam2.K @ np.c_[cam2.R, cam2.t]
    f = skew(p2 @ np.r_[np.zeros(3), 1.0]) @ p2 @ np.linalg.pinv(p1)
    x1, x2 = project(cam1, x), project(cam2, x)
    r = rectify_uncalibrated(f, x1, x2, (640, 480))
    a, b = apply(r.h_left, x1), apply(r.h_right, x2)
    np.testing.assert_allclose(a[:, 1], b[:, 1], atol=1e-6 * np.ptp(a[:, 1]))
    assert np.ptp(a[:, 1]) > 100  # not collapsed


def test_metrics_and_masks():
    gt = np.full((20, 30), 4.0)
    gt[:, 10:20] = 8.0
    mask = nonoccluded_mask(gt)
    assert not mask[:, :4].any()  # leaves the right image
    assert not mask[:, 6:10].any()  # hidden behind the near strip
    assert mask[:, 10:20].all()
    pred = gt + 0.5
    pred[0, 15] = np.nan
    err = disparity_errors(pred, gt, mask)
    assert err.bad[1.0] == pytest.approx(100.0 / mask.sum())
    assert err.bad[0.5] == pytest.approx(100.0 / mask.sum())  # 0.5 is not > 0.5
    assert err.epe == pytest.approx(0.5)


def stereo_root():
    for root in STEREO:
        if (root / "tsukuba" / "truedisp.row3.col3.pgm").is_file():
            return root
    pytest.skip("Middlebury stereo data not available")


def test_tsukuba_bad_pixels():
    from motion4d.io import read_disparity, read_image

    root = stereo_root() / "tsukuba"
    left, right = (
        read_image(root / "scene1.row3.col3.ppm"),
        read_image(root / "scene1.row3.col4.ppm"),
    )
    gt = np.nan_to_num(read_disparity(root / "truedisp.row3.col3.pgm", scale=16))
    mask = nonoccluded_mask(gt)
    assert mask.sum() == 84852  # the README's derived non-occluded count
    d = semi_global_matching(left, right, max_disparity=16)
    # OpenCV StereoSGBM scores 5.22 % here (README); the default is measured at 3.75 %
    assert disparity_errors(d, gt, mask).bad[1.0] < 5.22
