import numpy as np
import pytest

torch = pytest.importorskip("torch")

from motion4d.fourd.gauss4d_math import (  # noqa: E402
    consistency_loss,
    covariance_4d,
    opacity_entropy_loss,
    rotation_4d,
    slice_gaussians,
)


def test_rotation_4d_is_a_rotation_and_identity_at_unit_quaternions():
    g = torch.Generator().manual_seed(0)
    left, right = (
        torch.randn(6, 4, generator=g, dtype=torch.float64),
        torch.randn(6, 4, generator=g, dtype=torch.float64),
    )
    r = rotation_4d(left, right)
    eye = torch.eye(4, dtype=torch.float64)
    torch.testing.assert_close(r @ r.transpose(-1, -2), eye.expand(6, 4, 4))
    torch.testing.assert_close(torch.linalg.det(r), torch.ones(6, dtype=torch.float64))
    unit = torch.tensor([[1.0, 0, 0, 0]], dtype=torch.float64)
    torch.testing.assert_close(rotation_4d(unit, unit)[0], eye)
    # a generic pair mixes space and time: the Gaussians move (Sigma_xt != 0)
    cov = covariance_4d(left, right, torch.rand(6, 4, generator=g, dtype=torch.float64) + 0.1)
    assert cov[:, :3, 3].abs().max() > 1e-3


def test_slice_matches_brute_force_conditional():
    g = torch.Generator().manual_seed(3)
    left = torch.randn(1, 4, generator=g, dtype=torch.float64)
    right = torch.randn(1, 4, generator=g, dtype=torch.float64)
    scales = torch.tensor([[0.45, 0.3, 0.35, 0.5]], dtype=torch.float64)
    mu = torch.tensor([[0.1, -0.2, 0.05, 0.4]], dtype=torch.float64)
    cov = covariance_4d(left, right, scales)
    t = 0.75
    sl = slice_gaussians(mu, cov, t)
    # numerical conditional: moments of the 4D density on a 3D grid at time t
    ax = np.linspace(-2.2, 2.2, 81)
    xs = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    pts = np.column_stack([xs, np.full(len(xs), t)]) - mu.numpy()
    inv = np.linalg.inv(cov[0].numpy())
    dens = np.exp(-0.5 * np.einsum("ni,ij,nj->n", pts, inv, pts))
    dens /= np.sqrt((2 * np.pi) ** 4 * np.linalg.det(cov[0].numpy()))
    cell = (ax[1] - ax[0]) ** 3
    mass = dens.sum() * cell
    mean = (dens[:, None] * xs).sum(0) * cell / mass
    d = xs - mean
    c3 = (dens[:, None, None] * d[:, :, None] * d[:, None, :]).sum(0) * cell / mass
    s_tt = cov[0, 3, 3].item()
    # the marginal density at t is the mass; the slice weight is it times sqrt(2 pi s_tt)
    np.testing.assert_allclose(sl.weights[0].item(), mass * np.sqrt(2 * np.pi * s_tt), rtol=1e-3)
    np.testing.assert_allclose(sl.means[0].numpy(), mean, atol=1e-4)
    np.testing.assert_allclose(sl.covariances[0].numpy(), c3, atol=1e-3)
    # the sliced mean moves with the stated velocity
    sl2 = slice_gaussians(mu, cov, t + 0.01)
    torch.testing.assert_close((sl2.means - sl.means) / 0.01, sl.velocities)


def test_regularisers():
    v = torch.tensor([[1.0, 0, 0], [1.0, 0, 0], [0.0, 0, 0]])
    nb = torch.tensor([[1], [0], [0]])
    assert consistency_loss(v, nb).item() == pytest.approx(1 / 3)
    assert consistency_loss(v[:2], nb[:2]).item() == 0.0
    o = torch.tensor([0.5, 1.0 - 1e-9, 1e-9])
    assert opacity_entropy_loss(o).item() == pytest.approx(0.5 * np.log(2) / 3, rel=1e-3)
