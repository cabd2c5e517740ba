import itertools

import numpy as np
import pytest

from motion4d.geometry.camera import backproject, camera_to_c2w, project
from motion4d.geometry.pointmaps import align_pointmaps, fit_similarity, pointmap_from_depth
from motion4d.geometry.rotations import so3_exp, so3_log
from motion4d.synth.dynamic_scene import make_dynamic_scene


@pytest.fixture(scope="module")
def video():
    """A monocular orbiting camera over moving objects, with exact depth and flow."""
    scene = make_dynamic_scene("mixed", views=1, frames=5, size=64, samples=1, test_views=0)
    frames = list(scene.train)
    depths = np.stack([f.depth for f in frames])
    flows = [f.flow for f in frames[:-1]]
    h, w = depths.shape[1:]
    ys, xs = np.mgrid[0:h, 0:w]
    pix = np.column_stack([xs.ravel() + 0.5, ys.ravel() + 0.5]).astype(float)
    static = []
    for a, b in itertools.pairwise(frames):
        world = backproject(a.camera, pix, a.depth.ravel())
        uv, _ = project(b.camera, world)  # where a static point would go
        moved = np.linalg.norm(uv - (pix + a.flow.reshape(-1, 2)), axis=1) > 0.3
        static.append(~moved.reshape(h, w))
    static.append(static[-1])
    gt = np.stack([camera_to_c2w(f.camera) for f in frames])
    gt_rel = np.linalg.inv(gt[0]) @ gt  # frame 0's camera is the world
    return depths, frames[0].camera.K, flows, np.stack(static), gt_rel


def _errors(c2w, gt):
    rot = [
        np.degrees(np.linalg.norm(so3_log(a[:3, :3].T @ b[:3, :3])))
        for a, b in zip(c2w, gt, strict=True)
    ]
    pos = np.linalg.norm(c2w[:, :3, 3] - gt[:, :3, 3], axis=1)
    return max(rot), float(np.sqrt(np.mean(pos**2)))


def test_fit_similarity_is_exact_and_weighted():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3))
    r = so3_exp([0.3, -0.2, 0.9])
    y = 2.5 * x @ r.T + [1, 2, 3]
    s, rot, t = fit_similarity(x, y)
    assert s == pytest.approx(2.5) and np.allclose(rot, r) and np.allclose(t, [1, 2, 3])
    y[:10] += 50.0  # outliers given zero weight do not move the fit
    wts = np.r_[np.zeros(10), np.ones(40)]
    s, rot, t = fit_similarity(x, y, wts)
    assert s == pytest.approx(2.5) and np.allclose(rot, r)


def test_pointmap_from_depth_inverts_projection(video):
    depths, k, *_ = video
    pts = pointmap_from_depth(depths[0], k)
    uv = pts[..., :2] / pts[..., 2:] * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
    assert np.allclose(uv[3, 5], [5.5, 3.5]) and np.allclose(pts[..., 2], depths[0])


def test_static_points_give_the_camera_path(video):
    depths, k, flows, static, gt = video
    extent = np.ptp(gt[:, :3, 3], axis=0).max()
    fit = align_pointmaps(depths, k, flows, static_masks=static)
    rot_err, ate = _errors(fit.c2w, gt)
    assert rot_err < 1.0 and ate < 0.01 * max(extent, 1.0)
    masked_error = ate
    fit = align_pointmaps(depths, k, flows)  # moving objects included
    rot_err_all, ate_all = _errors(fit.c2w, gt)
    fit = align_pointmaps(depths, k, flows, static_masks=static, loss="linear")
    assert _errors(fit.c2w, gt)[1] > 2 * masked_error  # occlusions bias plain least squares
    assert ate_all > 2 * masked_error and rot_err_all > 2 * rot_err  # the masks matter


def test_per_frame_scale_is_recovered(video):
    depths, k, flows, static, gt = video
    factors = np.array([1.0, 1.3, 0.7, 1.1, 0.9])
    fit = align_pointmaps(
        depths * factors[:, None, None], k, flows, static_masks=static, scale=True
    )
    assert np.allclose(fit.scales, 1 / factors, rtol=1e-2)
    rot_err, _ = _errors(fit.c2w, gt)
    assert rot_err < 1.0


def test_bad_input(video):
    depths, k, flows, static, _ = video
    with pytest.raises(ValueError, match="T >= 2"):
        align_pointmaps(depths[:1], k, [])
    with pytest.raises(ValueError, match="negative"):
        align_pointmaps(-depths, k, flows)
    with pytest.raises(ValueError, match="give 4 consecutive flows"):
        align_pointmaps(depths, k, flows[:2])
    with pytest.raises(ValueError, match="static_masks must have shape"):
        align_pointmaps(depths, k, flows, static_masks=static[:, :10])
    with pytest.raises(ValueError, match="unknown loss"):
        align_pointmaps(depths, k, flows, loss="l3")
