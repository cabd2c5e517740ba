"""`lift_flow`: 3D displacements from the exact optical flow of a moving plane."""

import numpy as np
import pytest

from motion4d.fourd.flow_lift import lift_flow
from motion4d.geometry.camera import intrinsics_from_fov, look_at
from motion4d.types import Camera

SIZE = 64
MOVE = np.array([0.05, -0.03, 0.04])


def _camera(eye):
    pose = look_at(np.asarray(eye, dtype=float), np.zeros(3))
    return Camera(intrinsics_from_fov(np.radians(40.0), SIZE, SIZE), pose.R, pose.t, SIZE, SIZE)


def _plane_flow(cam, move):
    """Flow of the plane z = 0 translated by `move`, and its depth, at every pixel centre."""
    v, u = np.mgrid[0:SIZE, 0:SIZE] + 0.5
    k = cam.K
    rays = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], -1)
    dirs = rays @ cam.R  # camera to world: R^T d
    centre = -cam.R.T @ cam.t
    s = -centre[2] / dirs[..., 2]
    world = centre + s[..., None] * dirs
    cam_pts = (world + move) @ cam.R.T + cam.t
    uv = cam_pts[..., :2] / cam_pts[..., 2:] * np.diag(k)[:2] + k[:2, 2]
    depth = (world @ cam.R.T + cam.t)[..., 2]
    return uv - np.stack([u, v], -1), depth


def _points(n=200):
    rng = np.random.default_rng(1)
    return np.column_stack([rng.uniform(-0.4, 0.4, (n, 2)), np.zeros(n)])


def test_two_or_more_cameras_recover_the_3d_displacement():
    cams = [_camera(e) for e in ([3, 0, 2], [0, 3, 2], [-2, -2, 2.5])]
    flows, depths = zip(*(_plane_flow(c, MOVE) for c in cams), strict=True)
    disp, seen = lift_flow(
        _points(), cams, cams, np.stack(flows), depths=np.stack(depths), depth_tol=0.01
    )
    assert seen.all()
    # linearised at the start: second-order error only (|d| = 0.07 at 3.6 m)
    np.testing.assert_allclose(disp, np.broadcast_to(MOVE, disp.shape), atol=2e-3)


def test_one_camera_explains_its_flow_with_the_smallest_motion():
    cam = _camera([3, 0, 2])
    flow, _ = _plane_flow(cam, MOVE)
    disp, seen = lift_flow(_points(), [cam], [cam], flow[None])
    assert seen.all()
    ray = _points() - (-cam.R.T @ cam.t)
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    along = np.abs(np.sum(disp * ray, axis=1))
    assert along.max() < 1e-3  # nothing along the unobserved ray direction
    across = MOVE - np.sum(MOVE * ray, axis=1, keepdims=True) * ray
    np.testing.assert_allclose(disp, across, atol=3e-3)


def test_hidden_points_and_unreliable_flow_are_not_observed():
    cams = [_camera(e) for e in ([3, 0, 2], [0, 3, 2])]
    flows, depths = map(np.stack, zip(*(_plane_flow(c, MOVE) for c in cams), strict=True))
    pts = _points(50)
    below = pts - [0, 0, 0.3]  # under the plane: behind the visible surface in both cameras
    flows[1][:] = np.nan  # camera 1's flow is unreliable everywhere
    disp, seen = lift_flow(
        np.vstack([pts, below]), cams, cams, flows, depths=depths, depth_tol=0.05
    )
    assert seen[:50].all() and not seen[50:].any()
    assert (disp[50:] == 0).all()


def test_bad_shapes_raise():
    cam = _camera([3, 0, 2])
    with pytest.raises(ValueError, match="flows"):
        lift_flow(_points(), [cam], [cam], np.zeros((SIZE, SIZE, 2)))
    with pytest.raises(ValueError, match="camera pair"):
        lift_flow(_points(), [cam, cam], [cam], np.zeros((1, SIZE, SIZE, 2)))
