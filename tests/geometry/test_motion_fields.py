import numpy as np
import pytest

from motion4d.geometry.motion_fields import (
    GraphField,
    Particles,
    RigidTrajectory,
    farthest_point_sampling,
    fit_rigid,
    graph_to_particles,
    grid_to_particles,
    particles_to_graph,
    particles_to_grid,
    particles_to_rigid,
    rigid_to_particles,
    trajectory_error,
)
from motion4d.geometry.rotations import axis_angle_to_matrix, dq_from_rigid

TIMES = np.linspace(0, 1, 5)


def _rigid():
    rots = np.stack([axis_angle_to_matrix(np.array([0.3, 0.5, 1.0]), 1.2 * t) for t in TIMES])
    trans = np.stack([[0.5 * t, -0.2 * t, 0.1 * np.sin(3 * t)] for t in TIMES])
    return RigidTrajectory(TIMES, rots, trans)


def _cloud(n=300, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (n, 3))


def test_rigid_particles_round_trip_exact():
    rig = _rigid()
    u = _cloud()
    back = particles_to_rigid(rigid_to_particles(rig, u), reference=u)
    np.testing.assert_allclose(back.rotations, rig.rotations, atol=1e-10)
    np.testing.assert_allclose(back.translations, rig.translations, atol=1e-10)
    # interpolation between samples stays on the rigid path: distances preserved
    x = rig.apply(u[:10], 0.37)
    d0 = np.linalg.norm(u[:10, None] - u[None, :10], axis=-1)
    np.testing.assert_allclose(np.linalg.norm(x[:, None] - x[None], axis=-1), d0, atol=1e-10)


def test_fit_rigid_rejects_reflection_and_bad_weights():
    u = _cloud(20)
    mirrored = u * np.array([1, 1, -1.0])
    r, _ = fit_rigid(u, mirrored)
    assert np.linalg.det(r) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="weights"):
        fit_rigid(u, u, np.zeros(20))


def test_grid_round_trip_exact_for_rigid_motion():
    rig = _rigid()
    u = _cloud(400)
    parts = rigid_to_particles(rig, u)
    grid = particles_to_grid(parts, shape=(6, 6, 6))
    back = grid_to_particles(grid, u[:50])
    np.testing.assert_allclose(back.points, parts.points[:, :50], atol=1e-6)


def test_grid_round_trip_smooth_deformation_close():
    u = _cloud(2000, seed=1)

    def warp(x, t):
        return x + 0.15 * t * np.stack(
            [np.sin(x[:, 1]), np.cos(x[:, 0]) - 1, 0.5 * x[:, 0] * x[:, 1]], axis=1
        )

    parts = Particles(TIMES, np.stack([warp(u, t) for t in TIMES]))
    grid = particles_to_grid(parts, shape=(10, 10, 10))
    inner = u[np.abs(u).max(1) < 0.8][:100]
    back = grid_to_particles(grid, inner)
    truth = np.stack([warp(inner, t) for t in TIMES])
    motion = np.linalg.norm(truth[-1] - truth[0], axis=1).mean()
    err = np.linalg.norm(back.points - truth, axis=-1).max()
    assert err < 0.05 * motion


def test_graph_round_trip_articulated():
    # two rigid parts: each node sits well inside one, so the fit recovers each motion
    rng = np.random.default_rng(2)
    a = rng.uniform([-2, -0.3, -0.3], [-0.5, 0.3, 0.3], (300, 3))
    b = rng.uniform([0.5, -0.3, -0.3], [2, 0.3, 0.3], (300, 3))
    rig = _rigid()
    pts = np.concatenate(
        [np.broadcast_to(a, (len(TIMES), *a.shape)), rigid_to_particles(rig, b).points], axis=1
    )
    parts = Particles(TIMES, pts)
    graph = particles_to_graph(parts, 24, radius=0.15, neighbours=12)
    back = graph_to_particles(graph, pts[0], k=2)
    err = np.linalg.norm(back.points - pts, axis=-1)
    assert np.median(err) < 1e-6
    # a graph of one exact rigid node reproduces the rigid trajectory
    one = GraphField(
        TIMES, np.zeros((1, 3)), dq_from_rigid(rig.rotations, rig.translations)[:, None], [1.0]
    )
    np.testing.assert_allclose(
        graph_to_particles(one, b).points, rigid_to_particles(rig, b).points, atol=1e-9
    )
    np.testing.assert_allclose(one.apply(b, 0.5), rig.apply(b, 0.5), atol=1e-9)


def test_particles_interpolate_and_validate():
    p = Particles([0.0, 1.0], np.stack([np.zeros((2, 3)), np.ones((2, 3))]))
    np.testing.assert_allclose(p.at(0.25), 0.25)
    np.testing.assert_allclose(p.at(2.0), 1.0)
    with pytest.raises(ValueError, match="increasing"):
        Particles([1.0, 0.0], np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match="points"):
        Particles([0.0, 1.0], np.zeros((3, 2, 3)))
    idx = farthest_point_sampling(np.array([[0, 0, 0], [0.1, 0, 0], [5, 0, 0.0]]), 2, rng=0)
    assert set(idx.tolist()) in ({0, 2}, {1, 2})


def test_trajectory_error_ignores_match_offset_and_sees_drift():
    rig = _rigid()
    u = _cloud(50)
    truth = rigid_to_particles(rig, u)
    shifted = Particles(TIMES, truth.points + 0.01)  # same motion, offset surface
    assert trajectory_error(shifted, truth).max() < 1e-12
    drift = truth.points + np.linspace(0, 0.1, len(TIMES))[:, None, None] * np.array([1, 0, 0])
    err = trajectory_error(Particles(TIMES, drift), truth)
    np.testing.assert_allclose(err[-1], 0.1, atol=1e-9)
