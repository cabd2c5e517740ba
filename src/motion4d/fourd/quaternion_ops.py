"""Differentiable (torch) unit and dual quaternions for the deforming 4D models.

The torch counterparts of `motion4d.geometry.rotations` (numpy, float64) where a model
needs gradients: quaternions are (w, x, y, z); a unit dual quaternion is the real part
``q`` then the dual part ``0.5 (0, t) q``. `dq_blend` is dual-quaternion linear
blending (Kavan et al. [1]_) with the antipodality fix.

References
----------
.. [1] L. Kavan, S. Collins, J. Zara, C. O'Sullivan, "Geometric skinning with
   approximate dual quaternion blending", ACM Transactions on Graphics 27(4), 2008.
"""

from __future__ import annotations

import torch
from torch import Tensor

from motion4d.geometry.rotations import hamilton_product

__all__ = [
    "dq_apply",
    "dq_blend",
    "dq_from_rt",
    "dq_multiply",
    "quat_conjugate",
    "quat_multiply",
    "quat_nlerp",
    "quat_unit",
]


def quat_unit(q: Tensor) -> Tensor:
    """Normalise quaternions (..., 4)."""
    return q / torch.linalg.vector_norm(q, dim=-1, keepdim=True).clamp_min(1e-12)


def quat_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product ``a b`` of quaternions (..., 4)."""
    return torch.stack(hamilton_product(a.unbind(-1), b.unbind(-1)), dim=-1)


def quat_conjugate(q: Tensor) -> Tensor:
    """Conjugate (the inverse of a unit quaternion)."""
    return q * torch.tensor([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def quat_nlerp(q0: Tensor, q1: Tensor, a: float) -> Tensor:
    """Normalised linear interpolation along the shorter arc (``a`` = 0 gives q0)."""
    q0, q1 = quat_unit(q0), quat_unit(q1)
    q1 = torch.where((q0 * q1).sum(-1, keepdim=True) < 0, -q1, q1)
    return quat_unit((1 - a) * q0 + a * q1)


def dq_from_rt(quats: Tensor, trans: Tensor) -> Tensor:
    """Unit dual quaternions (..., 8) of rotations (..., 4) and translations (..., 3)."""
    q = quat_unit(quats)
    tq = torch.cat([torch.zeros_like(trans[..., :1]), trans], dim=-1)
    return torch.cat([q, 0.5 * quat_multiply(tq, q)], dim=-1)


def dq_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Dual quaternion product ``a b`` (b first, then a)."""
    real = quat_multiply(a[..., :4], b[..., :4])
    dual = quat_multiply(a[..., :4], b[..., 4:]) + quat_multiply(a[..., 4:], b[..., :4])
    return torch.cat([real, dual], dim=-1)


def dq_blend(dqs: Tensor, weights: Tensor) -> tuple[Tensor, Tensor]:
    """Blend dual quaternions (..., K, 8) with weights (..., K) ([1]_).

    Returns
    -------
    quats : Tensor of shape (..., 4)
        Rotation of the normalised blend.
    trans : Tensor of shape (..., 3)
    """
    sign = torch.where((dqs[..., :1, :4] * dqs[..., :4]).sum(-1) < 0, -1.0, 1.0)
    b = ((weights * sign)[..., None] * dqs).sum(dim=-2)
    n = torch.linalg.vector_norm(b[..., :4], dim=-1, keepdim=True).clamp_min(1e-12)
    q, e = b[..., :4] / n, b[..., 4:] / n
    t = 2.0 * quat_multiply(e, quat_conjugate(q))[..., 1:]
    return q, t


def dq_apply(quats: Tensor, trans: Tensor, points: Tensor) -> Tensor:
    """Rigid motions (rotation quaternions, translations) applied to points (..., 3)."""
    pq = torch.cat([torch.zeros_like(points[..., :1]), points], dim=-1)
    rotated = quat_multiply(quat_multiply(quats, pq), quat_conjugate(quats))[..., 1:]
    return rotated + trans
