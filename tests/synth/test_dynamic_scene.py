import numpy as np
import pytest

from motion4d.geometry.camera import backproject, project
from motion4d.synth.dynamic_scene import (
    SCENES,
    make_dynamic_scene,
    render_view,
    scene_objects,
    write_dynamic_scene,
)


@pytest.fixture(scope="module")
def mixed():
    return make_dynamic_scene("mixed", views=2, frames=3, size=32, samples=1)


def test_layout_and_splits(mixed):
    assert len(mixed.train) == 2 * 3
    # one held-out view at 3 + 2 times, and both training views at the 2 mid times
    assert len(mixed.test) == 5 + 2 * 2
    assert {f.time for f in mixed.train} == {0.0, 0.5, 1.0}
    assert {f.time for f in mixed.test} >= {0.25, 0.75}
    for f in mixed.train:
        assert f.image.shape == (32, 32, 3) and f.image.dtype == np.float32
        assert 0 <= f.image.min() and f.image.max() <= 1
        assert (f.depth > 0).all()
    assert mixed.track_points.shape == (3, 5 * 200, 3)


def test_depth_backprojects_onto_known_surface():
    # the static ball is a sphere of radius 0.4 at (0.55, -0.25, 0.4)
    objs = scene_objects("static")
    scene = make_dynamic_scene("static", views=1, frames=1, size=48, samples=1)
    fr = scene.train[0]
    ball = next(p for p in objs if p.name == "ball")
    a, c = ball.pose(0.0)
    ys, xs = np.mgrid[0:48, 0:48]
    uv = np.column_stack([xs.ravel() + 0.5, ys.ravel() + 0.5])
    world = backproject(fr.camera, uv, fr.depth.ravel().astype(np.float64))
    r = np.linalg.norm(world - c, axis=1)
    on_ball = np.abs(r - 0.4) < 1e-3
    assert on_ball.sum() > 30
    # with float32 depth the back-projection lies on the sphere to ~1e-5 relative
    assert np.median(np.abs(r[on_ball] - 0.4)) < 1e-4


def test_flow_agrees_with_tracks_and_static_background(mixed):
    # the background (floor, sky) does not move: flow of a static camera is zero there
    fr = mixed.train[0]
    assert fr.flow is not None
    moving = np.linalg.norm(fr.flow, axis=2) > 1e-3
    assert 0 < moving.mean() < 0.5
    # projected track points move by the flow found at their pixel (when visible)
    nxt = mixed.train[1]
    uv0, _ = project(fr.camera, mixed.track_points[0])
    uv1, _ = project(nxt.camera, mixed.track_points[1])
    pix = np.floor(uv0).astype(int)
    inside = (pix >= 0).all(1) & (pix < 32).all(1)
    errs = []
    for (j, i), a, b in zip(pix[inside], uv0[inside], uv1[inside], strict=True):
        pred = a + fr.flow[i, j]
        errs.append(np.linalg.norm(pred - b))
    # half the points are visible and move like the pixel they fall in (to < 1.5 px)
    assert np.median(errs) < 1.5


def test_render_view_is_deterministic_and_flow_zero_for_static():
    objs = scene_objects("static")
    cam = make_dynamic_scene("static", views=1, frames=1, size=16, samples=1).train[0].camera
    img0, d0, f0 = render_view(objs, cam, 0.0, next_camera=cam, next_time=1.0, samples=1)
    img1, d1, _ = render_view(objs, cam, 0.0, samples=1)
    np.testing.assert_array_equal(img0, img1)
    np.testing.assert_array_equal(d0, d1)
    np.testing.assert_allclose(f0, 0.0, atol=1e-3)


def test_orbit_camera_moves():
    sc = make_dynamic_scene("rigid", views=1, frames=2, size=16, samples=1)
    c0, c1 = sc.train[0].camera, sc.train[1].camera
    centre = lambda c: -(c.R.T @ c.t)  # noqa: E731
    assert np.linalg.norm(centre(c0) - centre(c1)) > 1.0


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="scene"):
        make_dynamic_scene("nope")
    with pytest.raises(ValueError, match="views"):
        make_dynamic_scene("static", views=0)
    with pytest.raises(ValueError, match="camera_motion"):
        make_dynamic_scene("static", size=8, frames=1, views=1, camera_motion="spin")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    sc = make_dynamic_scene("static", views=1, frames=1, size=8, samples=1)
    with pytest.raises(ValueError, match="not empty"):
        write_dynamic_scene(tmp_path / "full", sc)


def test_all_scenes_render():
    for name in SCENES:
        sc = make_dynamic_scene(name, views=1, frames=2, size=12, samples=1, test_views=0)
        assert len(sc.train) == 2


def test_texture_is_stable_on_box_faces():
    # hit points on a face carry rounding noise around u = +-1: the colour must not flip
    from motion4d.synth.dynamic_scene import _texture, scene_objects

    floor = next(p for p in scene_objects("static") if p.name == "floor")
    rng = np.random.default_rng(0)
    u = np.column_stack([rng.uniform(-1, 1, (200, 2)), np.ones(200)])
    for eps in (1e-12, -1e-12):
        noisy = u + np.array([0.0, 0.0, eps])
        np.testing.assert_allclose(_texture(noisy, floor), _texture(u, floor), atol=1e-9)


def test_test_height_places_held_out_cameras():
    from motion4d.geometry.camera import camera_center

    sc = make_dynamic_scene("static", views=2, frames=1, size=8, samples=1, test_height=1.6)
    assert camera_center(sc.test[0].camera)[2] == pytest.approx(1.6)
    assert camera_center(sc.train[0].camera)[2] == pytest.approx(1.6)
    with pytest.raises(ValueError, match="test_height"):
        make_dynamic_scene("static", views=1, frames=1, size=8, test_height=float("nan"))


def test_moving_mask_marks_exactly_the_moving_objects():
    from motion4d.synth.dynamic_scene import render_moving_mask, scene_objects

    sc = make_dynamic_scene("sfm", views=1, frames=2, size=32, samples=1, test_views=0)
    moving = render_moving_mask(scene_objects("sfm"), sc.train[0].camera, sc.train[0].time)
    assert moving.shape == (32, 32) and 0 < moving.mean() < 0.5
    static = make_dynamic_scene("static", views=1, frames=1, size=16, samples=1, test_views=0)
    assert not render_moving_mask(scene_objects("static"), static.train[0].camera, 0.0).any()
