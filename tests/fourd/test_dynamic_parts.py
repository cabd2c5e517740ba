"""Pieces of the dynamic models: rigidity priors, space-time densification, DQB in torch."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from motion4d.fourd.dynamic3d import neighbour_graph, rigidity_losses  # noqa: E402
from motion4d.fourd.gauss4d import Gauss4D, SpaceTimeDensify, render_4d  # noqa: E402
from motion4d.fourd.quaternion_ops import dq_apply, dq_blend, dq_from_rt  # noqa: E402
from motion4d.geometry.camera import intrinsics_from_fov, look_at  # noqa: E402
from motion4d.geometry.rotations import (  # noqa: E402
    axis_angle_to_matrix,
    dq_from_rigid,
    dq_to_rigid,
    matrix_to_quat,
)
from motion4d.geometry.rotations import dq_blend as np_dq_blend  # noqa: E402
from motion4d.types import Camera  # noqa: E402


def _rotation(angle):
    return torch.tensor(axis_angle_to_matrix(np.array([0.2, 0.4, 1.0]), angle), dtype=torch.float32)


def test_rigidity_losses_zero_for_rigid_motion_positive_for_stretch():
    rng = np.random.default_rng(0)
    m0 = torch.tensor(rng.uniform(-1, 1, (80, 3)), dtype=torch.float32)
    q0 = torch.tensor([1.0, 0, 0, 0]).repeat(80, 1)
    nb, w = neighbour_graph(m0.numpy(), 8)
    r = _rotation(0.7)
    q = torch.tensor(matrix_to_quat(r.double().numpy()), dtype=torch.float32).repeat(80, 1)
    moved = m0 @ r.T + torch.tensor([0.3, -0.1, 0.2])
    rig, rot, iso = rigidity_losses(moved, q, m0, q0, m0, nb, w)
    assert max(rig.item(), rot.item(), iso.item()) < 1e-5
    stretched = m0 * torch.tensor([1.3, 1.0, 1.0])
    rig, rot, iso = rigidity_losses(stretched, q0, m0, q0, m0, nb, w)
    assert rig.item() > 0.01 and iso.item() > 0.01 and rot.item() == 0.0


def test_torch_dq_blend_matches_numpy():
    rng = np.random.default_rng(1)
    rots = np.stack([axis_angle_to_matrix(rng.normal(size=3), rng.uniform(0, 2)) for _ in range(3)])
    trans = rng.normal(size=(3, 3))
    w = np.array([0.5, 0.3, 0.2])
    r_np, t_np = dq_to_rigid(np_dq_blend(dq_from_rigid(rots, trans), w))
    q = torch.tensor(matrix_to_quat(rots), dtype=torch.float64)
    dq = dq_from_rt(q, torch.tensor(trans))
    qb, tb = dq_blend(dq, torch.tensor(w))
    np.testing.assert_allclose(tb.numpy(), t_np, atol=1e-9)
    p = torch.tensor([[0.3, -0.2, 0.5]], dtype=torch.float64)
    np.testing.assert_allclose(
        dq_apply(qb, tb, p).numpy()[0], r_np @ p.numpy()[0] + t_np, atol=1e-9
    )


def test_space_time_densify_splits_long_lived_gaussians_in_time():
    pts = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.3, 0.0]])
    model = Gauss4D.from_points(
        pts, np.array([0.5, 0.5, 0.5]), np.full((3, 3), 0.5), time_scale=0.5
    )
    p = model.params
    for k in p:
        p[k] = p[k].detach().clone().requires_grad_(True)
    k = intrinsics_from_fov(np.radians(40.0), 24, 24)
    pose = look_at(np.array([0.0, -3.0, 0.5]), np.zeros(3))
    out = render_4d(p, Camera(k, pose.R, pose.t, 24, 24), 0.5)
    out.projected.means2d.retain_grad()
    opt = torch.optim.Adam([{"params": [v]} for v in p.values()])
    out.color.sum().backward()
    strategy = SpaceTimeDensify(start=0, stop=10, every=1, grad_threshold=0.0)
    state = strategy.initialize_state(3)
    strategy.step_post_backward(p, opt, state, out, 1, 10.0)
    # temporal std 0.5 > percent_dense_time: every Gaussian splits into two time samples
    assert p["means"].shape[0] == 6
    times = p["means"][:, 3].detach().numpy()
    assert np.ptp(times) > 0.05
    np.testing.assert_allclose(torch.exp(p["scales"][:, 3]).detach().numpy(), 0.5 / 1.6, rtol=1e-5)
    assert all(p[name] is opt.param_groups[i]["params"][0] for i, name in enumerate(p))
