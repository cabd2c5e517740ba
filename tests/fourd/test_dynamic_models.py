"""The dynamic 4D models on a tiny scene: a cluster of Gaussians translating in x."""

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from motion4d.fourd.data import SceneData  # noqa: E402
from motion4d.fourd.gaussians import Gaussians  # noqa: E402
from motion4d.fourd.initialization import initial_points, sequence_points  # noqa: E402
from motion4d.fourd.model import MODELS, load_model  # noqa: E402
from motion4d.geometry.camera import intrinsics_from_fov, look_at  # noqa: E402
from motion4d.types import Camera  # noqa: E402

SHIFT = np.array([0.3, 0.0, 0.0])
TIMES = (0.0, 0.5, 1.0)


def _cluster():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.25, 0.25, (60, 3))
    g = Gaussians.from_points(pts, rng.uniform(0.2, 1.0, (60, 3)), opacity=0.9, rng=0)
    return g, pts


def _cameras(n, size=32):
    k = intrinsics_from_fov(np.radians(40.0), size, size)
    cams = []
    for v in range(n):
        az = 2 * np.pi * v / n + 0.3
        pose = look_at(np.array([3.0 * np.cos(az), 3.0 * np.sin(az), 1.0]), np.zeros(3))
        cams.append(Camera(k, pose.R, pose.t, size, size))
    return cams


@pytest.fixture(scope="module")
def blob_scene(moving_views):
    g, pts = _cluster()
    views = moving_views(
        g, _cameras(4), TIMES, lambda t: torch.tensor(t * SHIFT, dtype=torch.float32)
    )
    scene = SceneData(**views, points=pts, colors=np.full(pts.shape, 0.5), name="blob")
    return scene, pts


def _displacement(model, t):
    return (model.means_at(t) - model.means_at(0.0)).mean(axis=0)


def test_dynamic3d_follows_translation(blob_scene, tmp_path):
    scene, pts = blob_scene
    model = MODELS.get("dynamic3d").function.fit(scene, iters=200, init="points", seed=0)
    # the fitted centres move with the ground truth at the training times and between them
    np.testing.assert_allclose(_displacement(model, 1.0), SHIFT, atol=0.06)
    np.testing.assert_allclose(_displacement(model, 0.25), 0.25 * SHIFT, atol=0.05)
    means, times = model.trajectories()
    assert means.shape == (3, len(model.means_at(0.0)), 3)
    np.testing.assert_allclose(times, TIMES)
    model.save(tmp_path / "model.npz")
    back = load_model(tmp_path / "model.npz")
    assert type(back) is type(model)
    np.testing.assert_allclose(back.means_at(0.7), model.means_at(0.7), atol=1e-6)
    with pytest.raises(ValueError, match="time"):
        model.render(scene.cameras[0], 1.5)


@pytest.mark.parametrize("iters", [40, 80])
def test_dynamic3d_second_time_gets_the_whole_motion(blob_scene, iters):
    # the second time has no velocity to extrapolate from: started at the first time's
    # centres, its few steps recovered a sixth to a third of the 2 px motion (0.023 and
    # 0.056 of 0.15) and later times inherited the shortfall; the lifted optical flow
    # starts it at the motion
    scene, _ = blob_scene
    fit = MODELS.get("dynamic3d").function.fit
    model = fit(scene, iters=iters, init="points", seed=0, first_fraction=0.5)
    np.testing.assert_allclose(_displacement(model, 0.5), 0.5 * SHIFT, atol=0.02)
    np.testing.assert_allclose(_displacement(model, 1.0), SHIFT, atol=0.02)


def test_dynamic3d_rejects_unknown_motion_init(blob_scene):
    with pytest.raises(ValueError, match="motion_init"):
        MODELS.get("dynamic3d").function.fit(blob_scene[0], iters=2, motion_init="guess")


def test_gauss4d_follows_translation(blob_scene, tmp_path):
    scene, pts = blob_scene
    model = MODELS.get("gauss4d").function.fit(scene, iters=300, init="points", seed=0)
    # held-out times (between the training times 0, 0.5, 1) render close to the truth:
    # less than half the error of the model frozen at time 0
    g, _ = _cluster()
    cam = _cameras(4)[1]
    errs, frozen = [], []
    with torch.no_grad():
        still = model.render(cam, 0.0).color.clamp(0, 1).numpy()
        for t in (0.25, 0.75):
            shift = torch.tensor(t * SHIFT, dtype=torch.float32)
            rest = (g.params[k] for k in ("scales", "quats", "opacities", "sh0", "shN"))
            want = Gaussians(g.params["means"] + shift, *rest).render(cam).color.numpy()
            got = model.render(cam, t).color.clamp(0, 1).numpy()
            errs.append(np.abs(got - want.clip(0, 1)).mean())
            frozen.append(np.abs(still - want.clip(0, 1)).mean())
    assert np.mean(errs) < 0.5 * np.mean(frozen)
    # the alive Gaussians' sliced means move with the cluster
    sl = model.slice_at(0.75)
    alive = (sl.weights * torch.sigmoid(model.params["opacities"])).numpy() > 0.3
    centre = model.means_at(0.75)[alive].mean(0)
    np.testing.assert_allclose(centre, pts.mean(0) + 0.75 * SHIFT, atol=0.08)
    model.save(tmp_path / "g4.npz")
    back = load_model(tmp_path / "g4.npz")
    np.testing.assert_allclose(back.means_at(0.3), model.means_at(0.3), atol=1e-6)
    with pytest.raises(ValueError, match="gauss4d"):
        MODELS.get("dynamic3d").function.load(tmp_path / "g4.npz")


def test_scaffold_follows_translation(blob_scene, tmp_path):
    scene, _ = blob_scene
    model = MODELS.get("scaffold").function.fit(
        scene, iters=150, init="depth", seed=0, num_init=400
    )
    np.testing.assert_allclose(_displacement(model, 1.0), SHIFT, atol=0.06)
    np.testing.assert_allclose(_displacement(model, 0.25), 0.25 * SHIFT, atol=0.05)
    # the scaffold nodes (lifted from KLT tracks with depth) move with the cluster
    nodes = model.scaffold.trans.numpy()
    np.testing.assert_allclose((nodes[-1] - nodes[0]).mean(0), SHIFT, atol=0.05)
    model.save(tmp_path / "sc.npz")
    back = load_model(tmp_path / "sc.npz")
    np.testing.assert_allclose(back.means_at(0.6), model.means_at(0.6), atol=1e-5)


def test_scaffold_needs_depth(blob_scene):
    from dataclasses import replace

    scene, _ = blob_scene
    with pytest.raises(ValueError, match="depth"):
        MODELS.get("scaffold").function.fit(replace(scene, depths=None), iters=2)


def test_models_need_two_times(blob_scene):
    scene, _ = blob_scene
    one = scene.at_time(0.0)
    for name in ("dynamic3d", "gauss4d", "scaffold"):
        with pytest.raises(ValueError, match="at least 2"):
            MODELS.get(name).function.fit(one, iters=2)


def test_select_subsets_images_cameras_times_views_and_depths(blob_scene):
    scene, pts = blob_scene
    keep = scene.views == 1
    sub = scene.select(keep)
    idx = np.flatnonzero(keep)
    np.testing.assert_array_equal(sub.images, scene.images[idx])
    np.testing.assert_array_equal(sub.depths, scene.depths[idx])
    np.testing.assert_array_equal(sub.times, scene.times[idx])
    assert (sub.views == 1).all() and sub.cameras == tuple(scene.cameras[i] for i in idx)
    np.testing.assert_array_equal(sub.points, pts)
    at = scene.at_time(scene.times[0])
    assert len(at.images) == int(np.isclose(scene.times, scene.times[0]).sum())
    with pytest.raises(ValueError, match="bool array"):
        scene.select(np.flatnonzero(keep))
    with pytest.raises(ValueError, match="bool array"):
        scene.select(keep[:-1])


def test_fit_meta_records_the_scene_and_the_fit(blob_scene):
    scene, _ = blob_scene
    meta = scene.fit_meta(7)
    assert meta == {
        "background": [float(c) for c in scene.background],
        "width": scene.images.shape[2],
        "height": scene.images.shape[1],
        "times": sorted({float(t) for t in scene.times}),
        "scene": scene.name,
        "iters": 7,
    }
    custom = scene.fit_meta(3, times=[0.0, 0.5], background=(1.0, 1.0, 1.0))
    assert custom["times"] == [0.0, 0.5] and custom["background"] == [1.0, 1.0, 1.0]


def _one_camera_per_time(scene):
    """Camera v at the v-th time only, no depth, no shipped points (the D-NeRF layout)."""
    keep = np.array([v == round(t * 2) for v, t in zip(scene.views, scene.times, strict=True)])
    return replace(scene.select(keep), depths=None, points=None, colors=None)


def test_sequence_points_pool_all_views_when_a_time_has_one(blob_scene):
    scene = _one_camera_per_time(blob_scene[0])
    assert len(scene.images) == 3
    got, source = sequence_points(scene, num=300, rng=0)
    flat = replace(scene, times=np.zeros(3))
    want = initial_points(flat, method="auto", num=300, rng=0)
    assert source == want.source
    np.testing.assert_array_equal(got.points, want.points)
    np.testing.assert_array_equal(got.colors, want.colors)
    # multi-view times, shipped points or another method: unchanged
    for sc, method in ((blob_scene[0], "auto"), (replace(scene, points=np.zeros((4, 3))), "auto")):
        assert sequence_points(sc, method=method)[0] is sc
    assert sequence_points(scene, method="frustum") == (scene, None)


@pytest.mark.parametrize("name", ["dynamic3d", "gauss4d"])
def test_dynamic_models_start_from_the_sequence(blob_scene, name):
    scene = _one_camera_per_time(blob_scene[0])
    model = MODELS.get(name).function.fit(scene, iters=4, num_init=200, seed=0)
    # before: each time's single view gave random common-view points ("frustum")
    assert model.meta["init"].startswith("sequence ")


def test_gauss4d_sequence_start_spans_the_sequence(blob_scene):
    scene = _one_camera_per_time(blob_scene[0])
    model = MODELS.get("gauss4d").function.fit(scene, iters=1, num_init=200, seed=0)
    t_mean = model.params["means"][:, 3].numpy()
    t_std = np.exp(model.params["scales"][:, 3].numpy())
    # times of the whole sequence, not the three training times only
    assert np.mean(np.min(np.abs(t_mean[:, None] - np.array(TIMES)), axis=1) > 0.01) > 0.8
    assert np.median(np.abs(t_std - np.sqrt(1.0 / 5.0))) < 0.02


def test_gauss4d_per_time_start_spans_the_sequence(blob_scene):
    # before: a temporal deviation of one time step, so each time saw about 1/T of the
    # start points and the static parts had to be fitted once per time
    model = MODELS.get("gauss4d").function.fit(blob_scene[0], iters=1, init="points", seed=0)
    t_std = np.exp(model.params["scales"][:, 3].numpy())
    assert np.median(np.abs(t_std - np.sqrt(1.0 / 5.0))) < 0.02
    explicit = MODELS.get("gauss4d").function.fit(
        blob_scene[0], iters=1, init="points", seed=0, time_scale=0.2
    )  # in time steps (0.5 here)
    assert np.median(np.abs(np.exp(explicit.params["scales"][:, 3].numpy()) - 0.1)) < 0.02


@pytest.mark.parametrize("bad", [0.5, float("nan"), float("inf")])
def test_dynamic3d_rejects_bad_lr_decay(blob_scene, bad):
    with pytest.raises(ValueError, match="lr_decay"):
        MODELS.get("dynamic3d").function.fit(blob_scene[0], iters=2, lr_decay=bad)


def test_gauss4d_temporal_means_move_at_lr_time(blob_scene):
    # before: the time column shared the positions' Adam group and only its gradient was
    # rescaled, which Adam's normalisation undoes, so lr_time had no effect (the times
    # moved at the position rate, 1.6e-4 x extent per step, about 0.02 in 20 steps here)
    fit = MODELS.get("gauss4d").function.fit
    start = fit(blob_scene[0], iters=1, init="points", seed=0, lr_time=0.0)
    t0 = start.params["means"][:, 3].numpy()
    assert np.allclose(t0, np.repeat(TIMES, len(t0) // len(TIMES)))
    fast = fit(blob_scene[0], iters=20, init="points", seed=0, lr_time=0.05)
    moved = np.abs(fast.params["means"][:, 3].numpy() - t0)
    # Adam moves a consistently pushed parameter about lr per step: up to 20 x 0.05
    assert moved.max() > 0.3


def test_neighbour_rotations_recover_each_part_rigid_motion():
    # two clusters far apart, each moved by its own rotation and translation: every
    # centre gets its own cluster's rotation (neighbours never cross the gap)
    from motion4d.fourd.dynamic3d import neighbour_graph, neighbour_rotations
    from motion4d.geometry.rotations import quat_to_matrix, rotvec_to_quat

    rng = np.random.default_rng(1)
    gap = np.array([5.0, 0.0, 0.0])
    a, b = rng.normal(0, 0.2, (80, 3)), rng.normal(0, 0.2, (80, 3)) + gap
    qa, qb = rotvec_to_quat([0.0, 0.0, 0.4]), rotvec_to_quat([0.3, -0.2, 0.0])
    moved = np.vstack([a @ quat_to_matrix(qa).T + 0.1, (b - gap) @ quat_to_matrix(qb).T])
    nb, w = neighbour_graph(np.vstack([a, b]), 10)
    q = neighbour_rotations(torch.tensor(np.vstack([a, b])), torch.tensor(moved), nb, w)
    np.testing.assert_allclose(q[:80].numpy(), np.tile(qa, (80, 1)), atol=1e-5)
    np.testing.assert_allclose(q[80:].numpy(), np.tile(qb, (80, 1)), atol=1e-5)


def test_dynamic3d_rejects_unknown_rotation_init(blob_scene):
    with pytest.raises(ValueError, match="rotation_init"):
        MODELS.get("dynamic3d").function.fit(blob_scene[0], iters=2, rotation_init="guess")
