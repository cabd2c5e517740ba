"""Start points of the Gaussian fits: the background sphere of a distant background."""

import numpy as np
import pytest

from motion4d.fourd.data import SceneData
from motion4d.fourd.initialization import background_points, initial_points
from motion4d.geometry.camera import intrinsics_from_fov, look_at
from motion4d.synth.dynamic_scene import render_view, scene_objects
from motion4d.types import Camera

TARGET = np.array([0.0, 0.0, 0.35])


def _ring(n=12, size=56):
    k = intrinsics_from_fov(np.radians(50.0), size, size)
    cams = []
    for v in range(n):
        az = -0.5 + 2 * np.pi * v / n
        pose = look_at(np.array([3.6 * np.cos(az), 3.6 * np.sin(az), 1.6]), TARGET)
        cams.append(Camera(k, pose.R, pose.t, size, size))
    return cams


def _scene(objects, cams):
    imgs = np.stack([render_view(objects, c, 0.0, samples=1)[0] for c in cams])
    return SceneData(imgs, tuple(cams), np.zeros(len(cams)))


def test_background_points_lie_on_the_sphere_where_a_camera_looks():
    cams = _ring(4, 16)
    rng = np.random.default_rng(0)
    imgs = rng.uniform(0, 1, (4, 16, 16, 3)).astype(np.float32)
    pts, cols = background_points(cams, imgs, 200, radius=9.0, rng=0)
    assert pts.shape == cols.shape == (200, 3)
    np.testing.assert_allclose(np.linalg.norm(pts - TARGET, axis=1), 9.0, rtol=1e-9)
    # each point is the far hit of a pixel ray of some camera, and has that pixel's colour
    found = np.zeros(200, bool)
    for c, img in zip(cams, imgs, strict=True):
        x = pts @ c.R.T + c.t
        uv = (x @ c.K.T)[:, :2] / x[:, 2:3]
        inside = (x[:, 2] > 0) & (uv >= 0).all(1) & (uv < 16).all(1)
        ij = np.clip(uv.astype(int), 0, 15)
        same = np.isclose(img[ij[:, 1], ij[:, 0]], cols).all(1)
        found |= inside & same
    assert found.all()
    with pytest.raises(ValueError, match="enclose"):
        background_points(cams, imgs, 10, radius=2.0)


def test_auto_start_seeds_a_distant_background_only_where_there_is_one():
    cams = _ring()
    objects = scene_objects("spheres")
    with_sky = initial_points(_scene(objects, cams), num=3000, rng=0)
    alone = [p for p in objects if p.shape != "sky"]
    without = initial_points(_scene(alone, cams), num=3000, rng=0)
    assert with_sky.source.endswith("+background")
    assert "background" not in without.source
    # the sphere (the last points) sits at the far end of the matched sky, radius ~12
    r = np.linalg.norm(with_sky.points - TARGET, axis=1)
    on_sphere = np.isclose(r, r[-1], rtol=1e-9)
    assert on_sphere.sum() >= len(with_sky.points) // 12
    assert 10.5 < r[-1] < 13.5
    assert (np.linalg.norm(without.points - TARGET, axis=1) < 6).mean() > 0.8
