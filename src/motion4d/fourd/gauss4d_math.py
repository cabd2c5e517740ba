"""4D Gaussians: covariance from a 4D rotation, slicing at a time, 4D regularisers.

A 4D Gaussian over ``(x, y, z, t)`` has a mean ``mu`` (4,) and the covariance
``Sigma = R S S^T R^T`` with a 4D rotation ``R = L(q_l) R(q_r)``: the product of a
left- and a right-isoclinic rotation given by two unit quaternions (Yang et al. [1]_,
eq. 5; every rotation of R^4 has this form). Conditioned on a time t it is the 3D
Gaussian ([1]_, eq. 7)

- mean ``mu_x + Sigma_xt / Sigma_tt (t - mu_t)``,
- covariance ``Sigma_xx - Sigma_xt Sigma_xt^T / Sigma_tt``,

whose opacity is multiplied by the marginal ``exp(-(t - mu_t)^2 / (2 Sigma_tt))``. The
velocity of the sliced mean is ``Sigma_xt / Sigma_tt``. The regularisers are those of
4D-Rotor Gaussian splatting (Duan et al. [2]_): the 4D consistency loss (velocities
close to the mean velocity of the 4D nearest neighbours) and the opacity entropy loss
``mean(-o log o)`` that drives opacities to 0 or 1.

References
----------
.. [1] Z. Yang, H. Yang, Z. Pan, L. Zhang, "Real-time Photorealistic Dynamic Scene
   Representation and Rendering with 4D Gaussian Splatting", ICLR 2024.
.. [2] Y. Duan, F. Wei, Q. Dai, Y. He, W. Chen, B. Chen, "4D-Rotor Gaussian Splatting:
   Towards Efficient Novel View Synthesis for Dynamic Scenes", SIGGRAPH 2024.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from motion4d.fourd.quaternion_ops import quat_unit

__all__ = [
    "Slice4D",
    "consistency_loss",
    "covariance_4d",
    "opacity_entropy_loss",
    "rotation_4d",
    "slice_gaussians",
]


def rotation_4d(left: Tensor, right: Tensor) -> Tensor:
    """4D rotations ``L(q_l) R(q_r)`` of pairs of quaternions ([1]_, eq. 5).

    Parameters
    ----------
    left, right : Tensor of shape (..., 4)
        Quaternions ``(a, b, c, d)`` and ``(p, q, r, s)``, normalised here.

    Returns
    -------
    Tensor of shape (..., 4, 4)
        Orthogonal with determinant +1; coordinates ordered (x, y, z, t).
    """
    a, b, c, d = quat_unit(left).unbind(-1)
    p, q, r, s = quat_unit(right).unbind(-1)
    lm = torch.stack(
        [
            torch.stack([a, -b, -c, -d], -1),
            torch.stack([b, a, -d, c], -1),
            torch.stack([c, d, a, -b], -1),
            torch.stack([d, -c, b, a], -1),
        ],
        -2,
    )
    rm = torch.stack(
        [
            torch.stack([p, -q, -r, -s], -1),
            torch.stack([q, p, s, -r], -1),
            torch.stack([r, -s, p, q], -1),
            torch.stack([s, r, -q, p], -1),
        ],
        -2,
    )
    return lm @ rm


def covariance_4d(left: Tensor, right: Tensor, scales: Tensor) -> Tensor:
    """4D covariances ``R S S^T R^T``.

    Parameters
    ----------
    left, right : Tensor of shape (N, 4)
    scales : Tensor of shape (N, 4)
        Standard deviations along the rotated axes (> 0, activated).

    Returns
    -------
    Tensor of shape (N, 4, 4)
    """
    m = rotation_4d(left, right) * scales[..., None, :]
    return m @ m.transpose(-1, -2)


class Slice4D(NamedTuple):
    """4D Gaussians conditioned on one time.

    Attributes
    ----------
    means : Tensor of shape (N, 3)
    covariances : Tensor of shape (N, 3, 3)
    weights : Tensor of shape (N,)
        Marginal ``exp(-(t - mu_t)^2 / (2 Sigma_tt))`` that multiplies the opacity.
    velocities : Tensor of shape (N, 3)
        ``Sigma_xt / Sigma_tt``, the time derivative of the sliced mean.
    """

    means: Tensor
    covariances: Tensor
    weights: Tensor
    velocities: Tensor


def slice_gaussians(means: Tensor, covariances: Tensor, t: float) -> Slice4D:
    """Condition 4D Gaussians on time `t` ([1]_, eq. 7).

    Parameters
    ----------
    means : Tensor of shape (N, 4)
        (x, y, z, t) means.
    covariances : Tensor of shape (N, 4, 4)
    t : float

    Returns
    -------
    Slice4D
    """
    s_tt = covariances[:, 3, 3].clamp_min(1e-12)
    s_xt = covariances[:, :3, 3]
    vel = s_xt / s_tt[:, None]
    dt = float(t) - means[:, 3]
    mean3 = means[:, :3] + vel * dt[:, None]
    cov3 = covariances[:, :3, :3] - s_xt[:, :, None] * s_xt[:, None, :] / s_tt[:, None, None]
    weight = torch.exp(-0.5 * dt * dt / s_tt)
    return Slice4D(mean3, cov3, weight, vel)


def consistency_loss(velocities: Tensor, neighbours: Tensor) -> Tensor:
    """4D consistency loss of [2]_: ``mean_i |v_i - mean_{j in N(i)} v_j|_1``.

    Parameters
    ----------
    velocities : Tensor of shape (N, 3)
    neighbours : Tensor of shape (N, K), int64
        Indices of each Gaussian's nearest neighbours in space-time.

    Returns
    -------
    Tensor
        Scalar.
    """
    return (velocities - velocities[neighbours].mean(dim=1)).abs().sum(dim=1).mean()


def opacity_entropy_loss(opacities: Tensor) -> Tensor:
    """Opacity entropy ``mean(-o log o)`` of [2]_ (opacities in (0, 1))."""
    o = opacities.clamp(1e-6, 1 - 1e-6)
    return (-o * torch.log(o)).mean()
