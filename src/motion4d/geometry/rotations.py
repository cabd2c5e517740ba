"""Rotations and rigid motions: SO(3), SE(3), unit and dual quaternions.

Everything is numpy float64 and batched over leading axes: a function documented
for ``(..., 3, 3)`` accepts a single matrix or any stack of them. Quaternions are
``(w, x, y, z)`` with the scalar first. Small-angle (and, for the logarithm,
near-pi) cases use dedicated branches so that round trips are exact to about
1e-12 everywhere.

References
----------
.. [1] E. Eade, "Lie Groups for 2D and 3D Transformations", technical note, 2013
   (closed forms of exp / log on SO(3) and SE(3) and their Taylor expansions).
.. [2] S. W. Shepperd, "Quaternion from rotation matrix", Journal of Guidance and
   Control 1(3), 1978.
.. [3] L. Kavan, S. Collins, J. Zara, C. O'Sullivan, "Geometric skinning with
   approximate dual quaternion blending", ACM Transactions on Graphics 27(4), 2008.
.. [4] R. Hartley, J. Trumpf, Y. Dai, H. Li, "Rotation averaging", International
   Journal of Computer Vision 103(3), 2013 (chordal L2 mean).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from motion4d.types import RigidMotion

__all__ = [
    "average_rotations",
    "axis_angle_to_matrix",
    "dq_blend",
    "dq_conjugate",
    "dq_from_rigid",
    "dq_multiply",
    "dq_normalize",
    "dq_to_rigid",
    "matrix_to_axis_angle",
    "matrix_to_quat",
    "project_to_so3",
    "quat_conjugate",
    "quat_multiply",
    "quat_normalize",
    "quat_rotate",
    "quat_slerp",
    "quat_to_matrix",
    "quat_to_rotvec",
    "rigid_apply",
    "rigid_compose",
    "rigid_from_matrix",
    "rigid_inverse",
    "rotvec_to_quat",
    "se3_exp",
    "se3_log",
    "skew",
    "so3_exp",
    "so3_log",
    "vee",
]

# Below this angle (radians) the Taylor series replace the closed forms.
_SMALL = 1e-4


def _as_vectors(v: object, name: str, dim: int) -> np.ndarray:
    arr = np.asarray(v, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != dim:
        raise ValueError(f"{name} must have shape (..., {dim}); got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def _as_matrices(m: object, name: str, rows: int, cols: int) -> np.ndarray:
    arr = np.asarray(m, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-2:] != (rows, cols):
        raise ValueError(f"{name} must have shape (..., {rows}, {cols}); got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def skew(v: object) -> np.ndarray:
    """Return the skew-symmetric cross-product matrix [v]_x.

    Parameters
    ----------
    v : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3, 3)
        ``skew(v) @ u == cross(v, u)``.
    """
    v = _as_vectors(v, "v", 3)
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def vee(m: object) -> np.ndarray:
    """Return the vector of the antisymmetric part of a 3 x 3 matrix (inverse of `skew`).

    Parameters
    ----------
    m : array_like of shape (..., 3, 3)

    Returns
    -------
    ndarray of shape (..., 3)
    """
    m = _as_matrices(m, "m", 3, 3)
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def _exp_coefficients(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return A = sin t / t, B = (1 - cos t) / t^2, C = (t - sin t) / t^3, with series near 0."""
    small = theta < _SMALL
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    a = np.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, np.sin(t) / t)
    half = np.sin(t / 2.0) / t
    b = np.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, 2.0 * half * half)
    c_small = theta < 1e-2
    tc = np.where(c_small, 1.0, theta)
    c = np.where(
        c_small,
        1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        (tc - np.sin(tc)) / (tc * tc * tc),
    )
    return a, b, c


def so3_exp(rotvec: object) -> np.ndarray:
    """Map rotation vectors to rotation matrices (Rodrigues' formula, [1]_).

    Parameters
    ----------
    rotvec : array_like of shape (..., 3)
        Axis times angle (radians).

    Returns
    -------
    ndarray of shape (..., 3, 3)
        ``R = I + A [w]_x + B [w]_x^2`` with ``A = sin(t) / t``, ``B = (1 - cos t) / t^2``.
    """
    w = _as_vectors(rotvec, "rotvec", 3)
    theta = np.linalg.norm(w, axis=-1)
    a, b, _ = _exp_coefficients(theta)
    k = skew(w)
    return np.eye(3) + a[..., None, None] * k + b[..., None, None] * (k @ k)


def so3_log(R: object) -> np.ndarray:
    """Map rotation matrices to rotation vectors (the inverse of `so3_exp`).

    Parameters
    ----------
    R : array_like of shape (..., 3, 3)
        Rotation matrices.

    Returns
    -------
    ndarray of shape (..., 3)
        Rotation vectors with angle in [0, pi].

    Notes
    -----
    The angle is ``atan2(|vee(R)|, (tr R - 1) / 2)``, accurate at every angle. For
    angles above pi / 2 the axis comes from the symmetric part ``(R + R^T) / 2 =
    cos(t) I + (1 - cos t) a a^T`` instead of the vanishing antisymmetric part.
    """
    r = _as_matrices(R, "R", 3, 3)
    v = vee(r)
    s = np.linalg.norm(v, axis=-1)
    c = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arctan2(s, c)
    # Antisymmetric branch: w = theta / sin(theta) * v.
    small = theta < _SMALL
    safe_s = np.where(small, 1.0, s)
    t2 = theta * theta
    factor = np.where(small, 1.0 + t2 / 6.0 + 7.0 * t2 * t2 / 360.0, theta / safe_s)
    out = factor[..., None] * v
    # Symmetric branch for theta > pi / 2.
    big = c < 0.0
    if np.any(big):
        rb = r[big]
        cb = c[big]
        sym = 0.5 * (rb + np.swapaxes(rb, -1, -2)) - cb[:, None, None] * np.eye(3)
        aat = sym / (1.0 - cb)[:, None, None]
        diag = np.diagonal(aat, axis1=-2, axis2=-1)
        idx = np.argmax(diag, axis=-1)
        rows = np.arange(rb.shape[0])
        col = aat[rows, :, idx]
        axis = col / np.sqrt(np.maximum(diag[rows, idx], 1e-300))[:, None]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        sign = np.where(np.sum(axis * v[big], axis=-1) < 0.0, -1.0, 1.0)
        out[big] = (sign * theta[big])[:, None] * axis
    return out


def axis_angle_to_matrix(axis: object, angle: object) -> np.ndarray:
    """Rotation matrices from axes (normalised here) and angles in radians.

    Parameters
    ----------
    axis : array_like of shape (..., 3)
        Non-zero rotation axes.
    angle : array_like of shape (...)
        Angles in radians.

    Returns
    -------
    ndarray of shape (..., 3, 3)
    """
    ax = _as_vectors(axis, "axis", 3)
    norm = np.linalg.norm(ax, axis=-1, keepdims=True)
    if np.any(norm == 0.0):
        raise ValueError("axis must be non-zero")
    ang = np.asarray(angle, dtype=np.float64)
    return so3_exp(ax / norm * ang[..., None])


def matrix_to_axis_angle(R: object) -> tuple[np.ndarray, np.ndarray]:
    """Unit axes and angles in [0, pi] of rotation matrices (axis x for the identity).

    Parameters
    ----------
    R : array_like of shape (..., 3, 3)

    Returns
    -------
    axis : ndarray of shape (..., 3)
    angle : ndarray of shape (...)
    """
    w = so3_log(R)
    angle = np.linalg.norm(w, axis=-1)
    safe = np.where(angle > 0.0, angle, 1.0)
    axis = np.where((angle > 0.0)[..., None], w / safe[..., None], np.array([1.0, 0.0, 0.0]))
    return axis, angle


def project_to_so3(M: object) -> np.ndarray:
    """Nearest rotation matrix in the Frobenius norm (SVD with det correction).

    Parameters
    ----------
    M : array_like of shape (..., 3, 3)

    Returns
    -------
    ndarray of shape (..., 3, 3)
    """
    m = _as_matrices(M, "M", 3, 3)
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    d = np.where(d == 0.0, 1.0, d)
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    return u @ vt


# ---------------------------------------------------------------- quaternions


def quat_normalize(q: object) -> np.ndarray:
    """Scale quaternions to unit norm.

    Parameters
    ----------
    q : array_like of shape (..., 4)
        (w, x, y, z), non-zero.

    Returns
    -------
    ndarray of shape (..., 4)
    """
    q = _as_vectors(q, "q", 4)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0.0):
        raise ValueError("q must be non-zero quaternions")
    return q / n


def quat_multiply(q0: object, q1: object) -> np.ndarray:
    """Hamilton product ``q0 * q1`` (rotation by q1 first, then q0).

    Parameters
    ----------
    q0, q1 : array_like of shape (..., 4)
        (w, x, y, z); broadcast against each other.

    Returns
    -------
    ndarray of shape (..., 4)
    """
    a = _as_vectors(q0, "q0", 4)
    b = _as_vectors(q1, "q1", 4)
    return _qmul(a, b)


def hamilton_product(a: Sequence[Any], b: Sequence[Any]) -> list[Any]:
    """The (w, x, y, z) components of the Hamilton product ``a b`` of two quaternions.

    `a` and `b` are the four components of each (numpy arrays or torch tensors, or
    anything else with ``*``, ``+`` and ``-``); the caller stacks the result. Shared by
    `quat_multiply` here and its torch counterpart `motion4d.fourd.quaternion_ops`.
    """
    w0, x0, y0, z0 = a
    w1, x1, y1, z1 = b
    return [
        w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1,
        w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
        w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1,
        w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1,
    ]


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack(hamilton_product(np.moveaxis(a, -1, 0), np.moveaxis(b, -1, 0)), axis=-1)


def quat_conjugate(q: object) -> np.ndarray:
    """Conjugate (w, -x, -y, -z): the inverse of a unit quaternion.

    Parameters
    ----------
    q : array_like of shape (..., 4)

    Returns
    -------
    ndarray of shape (..., 4)
    """
    q = _as_vectors(q, "q", 4)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_rotate(q: object, v: object) -> np.ndarray:
    """Rotate vectors by unit quaternions, ``q v q*``.

    Parameters
    ----------
    q : array_like of shape (..., 4)
    v : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3)
    """
    return np.einsum("...ij,...j->...i", quat_to_matrix(q), _as_vectors(v, "v", 3))


def quat_to_matrix(q: object) -> np.ndarray:
    """Rotation matrices of unit quaternions (normalised here).

    Parameters
    ----------
    q : array_like of shape (..., 4)
        (w, x, y, z).

    Returns
    -------
    ndarray of shape (..., 3, 3)
    """
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    rows = [
        [1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
        [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
        [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def matrix_to_quat(R: object) -> np.ndarray:
    """Unit quaternions of rotation matrices (Shepperd's method [2]_), with w >= 0.

    Parameters
    ----------
    R : array_like of shape (..., 3, 3)

    Returns
    -------
    ndarray of shape (..., 4)
        (w, x, y, z); the sign is chosen so that w >= 0 (and the first non-zero
        component is positive when w = 0).
    """
    r = _as_matrices(R, "R", 3, 3)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    tr = m00 + m11 + m22
    # The four candidate denominators 4 w^2, 4 x^2, 4 y^2, 4 z^2; use the largest.
    cands = np.stack(
        [1.0 + tr, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22],
        axis=-1,
    )
    choice = np.argmax(cands, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cands, choice[..., None], -1)[..., 0], 1e-300))
    d21 = r[..., 2, 1] - r[..., 1, 2]
    d02 = r[..., 0, 2] - r[..., 2, 0]
    d10 = r[..., 1, 0] - r[..., 0, 1]
    s01 = r[..., 0, 1] + r[..., 1, 0]
    s02 = r[..., 0, 2] + r[..., 2, 0]
    s12 = r[..., 1, 2] + r[..., 2, 1]
    q = np.empty((*r.shape[:-2], 4))
    opts = [
        np.stack([s, d21 / s, d02 / s, d10 / s], axis=-1),
        np.stack([d21 / s, s, s01 / s, s02 / s], axis=-1),
        np.stack([d02 / s, s01 / s, s, s12 / s], axis=-1),
        np.stack([d10 / s, s02 / s, s12 / s, s], axis=-1),
    ]
    for k in range(4):
        sel = choice == k
        q[sel] = opts[k][sel]
    q = 0.5 * q
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return _canonical_quat(q)


def _canonical_quat(q: np.ndarray) -> np.ndarray:
    first = np.take_along_axis(q, np.argmax(np.abs(q) > 1e-15, axis=-1)[..., None], -1)[..., 0]
    flip = (q[..., 0] < 0.0) | ((q[..., 0] == 0.0) & (first < 0.0))
    return np.where(flip[..., None], -q, q)


def rotvec_to_quat(rotvec: object) -> np.ndarray:
    """Unit quaternions (w >= 0) of rotation vectors.

    Parameters
    ----------
    rotvec : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 4)
    """
    w = _as_vectors(rotvec, "rotvec", 3)
    theta = np.linalg.norm(w, axis=-1)
    small = theta < _SMALL
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    # sin(t / 2) / t with its series near 0.
    k = np.where(small, 0.5 - t2 / 48.0 + t2 * t2 / 3840.0, np.sin(t / 2.0) / t)
    q = np.concatenate([np.cos(theta / 2.0)[..., None], k[..., None] * w], axis=-1)
    return q


def quat_to_rotvec(q: object) -> np.ndarray:
    """Rotation vectors (angle in [0, pi]) of unit quaternions (normalised here).

    Parameters
    ----------
    q : array_like of shape (..., 4)

    Returns
    -------
    ndarray of shape (..., 3)
    """
    q = quat_normalize(q)
    q = np.where((q[..., 0] < 0.0)[..., None], -q, q)
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1)
    w = q[..., 0]
    small = n < _SMALL
    safe = np.where(small, 1.0, n)
    # 2 atan2(n, w) / n with its series near n = 0 (then w ~ 1).
    r2 = (n / np.where(small, w, 1.0)) ** 2
    factor = np.where(
        small, 2.0 / w * (1.0 - r2 / 3.0 + r2 * r2 / 5.0), 2.0 * np.arctan2(n, w) / safe
    )
    return factor[..., None] * v


def quat_slerp(q0: object, q1: object, t: object) -> np.ndarray:
    """Spherical linear interpolation along the shorter arc.

    Parameters
    ----------
    q0, q1 : array_like of shape (..., 4)
        Unit quaternions (normalised here).
    t : array_like of shape (...)
        Interpolation parameter: 0 gives q0, 1 gives q1 (or -q1).

    Returns
    -------
    ndarray of shape (..., 4)
    """
    a = quat_normalize(q0)
    b = quat_normalize(q1)
    tt = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0.0, -b, b)
    dot = np.abs(dot)
    # q0 * (q0^-1 q1)^t, written with the relative rotation vector for accuracy.
    rel = _qmul(a * np.array([1.0, -1.0, -1.0, -1.0]), b)
    step = rotvec_to_quat(quat_to_rotvec(rel) * tt)
    return _qmul(a, step)


# ---------------------------------------------------------------- SE(3)


def se3_exp(xi: object) -> np.ndarray:
    """Exponential map of se(3): twists to 4 x 4 rigid transforms ([1]_).

    Parameters
    ----------
    xi : array_like of shape (..., 6)
        Twists ``(rho, omega)``: translational part first, rotation vector last.

    Returns
    -------
    ndarray of shape (..., 4, 4)
        ``[[exp(omega), V rho], [0, 1]]`` with ``V = I + B [w]_x + C [w]_x^2``.
    """
    x = _as_vectors(xi, "xi", 6)
    rho, w = x[..., :3], x[..., 3:]
    theta = np.linalg.norm(w, axis=-1)
    a, b, c = _exp_coefficients(theta)
    k = skew(w)
    k2 = k @ k
    rot = np.eye(3) + a[..., None, None] * k + b[..., None, None] * k2
    v = np.eye(3) + b[..., None, None] * k + c[..., None, None] * k2
    out = np.zeros((*x.shape[:-1], 4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = np.einsum("...ij,...j->...i", v, rho)
    out[..., 3, 3] = 1.0
    return out


def se3_log(T: object) -> np.ndarray:
    """Logarithm of rigid transforms (the inverse of `se3_exp`).

    Parameters
    ----------
    T : array_like of shape (..., 4, 4)
        Homogeneous rigid transforms.

    Returns
    -------
    ndarray of shape (..., 6)
        ``(rho, omega)`` with ``rho = V^-1 t``, ``V^-1 = I - [w]_x / 2 + D [w]_x^2``
        and ``D = (1 - A / (2 B)) / t^2``.
    """
    m = _as_matrices(T, "T", 4, 4)
    w = so3_log(m[..., :3, :3])
    theta = np.linalg.norm(w, axis=-1)
    small = theta < 1e-2
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    d = np.where(
        small,
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0,
        (1.0 - t * np.sin(t) / (2.0 * (1.0 - np.cos(t)))) / (t * t),
    )
    k = skew(w)
    vinv = np.eye(3) - 0.5 * k + d[..., None, None] * (k @ k)
    rho = np.einsum("...ij,...j->...i", vinv, m[..., :3, 3])
    return np.concatenate([rho, w], axis=-1)


def rigid_from_matrix(T: object) -> RigidMotion:
    """Build a `RigidMotion` from a 4 x 4 (or 3 x 4) matrix [R | t]."""
    m = np.asarray(T, dtype=np.float64)
    if m.shape not in ((4, 4), (3, 4)):
        raise ValueError(f"T must have shape (4, 4) or (3, 4); got {m.shape}")
    return RigidMotion(m[:3, :3], m[:3, 3])


def rigid_compose(a: RigidMotion, b: RigidMotion) -> RigidMotion:
    """Composition ``a o b``: apply b first, then a.

    Returns
    -------
    RigidMotion
        ``x -> R_a (R_b x + t_b) + t_a``.
    """
    return RigidMotion(project_to_so3(a.R @ b.R), a.R @ b.t + a.t)


def rigid_inverse(a: RigidMotion) -> RigidMotion:
    """Inverse motion ``x -> R^T (x - t)``."""
    return RigidMotion(a.R.T, -(a.R.T @ a.t))


def rigid_apply(motion: RigidMotion, points: object) -> np.ndarray:
    """Apply a rigid motion to points.

    Parameters
    ----------
    motion : RigidMotion
    points : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3)
    """
    p = _as_vectors(points, "points", 3)
    return p @ motion.R.T + motion.t


# ---------------------------------------------------------------- dual quaternions


def dq_from_rigid(rotation: object, translation: object) -> np.ndarray:
    """Unit dual quaternions of rigid motions ``x -> R x + t``.

    Parameters
    ----------
    rotation : array_like of shape (..., 3, 3) or (..., 4)
        Rotation matrices or unit quaternions (w, x, y, z).
    translation : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 8)
        Real part ``q`` then dual part ``0.5 (0, t) q``, each (w, x, y, z).
    """
    rot = np.asarray(rotation, dtype=np.float64)
    q = matrix_to_quat(rot) if rot.shape[-2:] == (3, 3) else quat_normalize(rot)
    t = _as_vectors(translation, "translation", 3)
    tq = np.concatenate([np.zeros((*t.shape[:-1], 1)), t], axis=-1)
    dual = 0.5 * _qmul(tq, q)
    q, dual = np.broadcast_arrays(q, dual)
    return np.concatenate([q, dual], axis=-1)


def dq_to_rigid(dq: object) -> tuple[np.ndarray, np.ndarray]:
    """Rotation matrices and translations of (normalised here) dual quaternions.

    Parameters
    ----------
    dq : array_like of shape (..., 8)

    Returns
    -------
    R : ndarray of shape (..., 3, 3)
    t : ndarray of shape (..., 3)
    """
    d = dq_normalize(dq)
    q, e = d[..., :4], d[..., 4:]
    t = 2.0 * _qmul(e, q * np.array([1.0, -1.0, -1.0, -1.0]))[..., 1:]
    return quat_to_matrix(q), t


def dq_multiply(a: object, b: object) -> np.ndarray:
    """Dual quaternion product ``a b`` (the motion b first, then a).

    Parameters
    ----------
    a, b : array_like of shape (..., 8)

    Returns
    -------
    ndarray of shape (..., 8)
    """
    a = _as_vectors(a, "a", 8)
    b = _as_vectors(b, "b", 8)
    real = _qmul(a[..., :4], b[..., :4])
    dual = _qmul(a[..., :4], b[..., 4:]) + _qmul(a[..., 4:], b[..., :4])
    return np.concatenate([real, dual], axis=-1)


def dq_conjugate(dq: object) -> np.ndarray:
    """Quaternion conjugate of both parts: the inverse of a unit dual quaternion.

    Parameters
    ----------
    dq : array_like of shape (..., 8)

    Returns
    -------
    ndarray of shape (..., 8)
    """
    d = _as_vectors(dq, "dq", 8)
    return d * np.array([1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0])


def dq_normalize(dq: object) -> np.ndarray:
    """Project dual quaternions onto unit dual quaternions.

    Divides by the norm of the real part and removes the component of the dual
    part along the real part, so that ``|q| = 1`` and ``<q, e> = 0``.

    Parameters
    ----------
    dq : array_like of shape (..., 8)

    Returns
    -------
    ndarray of shape (..., 8)
    """
    d = _as_vectors(dq, "dq", 8)
    q, e = d[..., :4], d[..., 4:]
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0.0):
        raise ValueError("dq must have a non-zero real part")
    q = q / n
    e = e / n
    e = e - np.sum(q * e, axis=-1, keepdims=True) * q
    return np.concatenate([q, e], axis=-1)


def dq_blend(dqs: object, weights: object) -> np.ndarray:
    """Dual-quaternion linear blending (DLB) of Kavan et al. [3]_.

    Parameters
    ----------
    dqs : array_like of shape (..., K, 8)
        K unit dual quaternions to blend.
    weights : array_like of shape (..., K)
        Non-negative blend weights (need not sum to one).

    Returns
    -------
    ndarray of shape (..., 8)
        ``normalize(sum_k w_k s_k dq_k)`` where ``s_k = +-1`` puts every real part on
        the hemisphere of the first one (antipodality).
    """
    d = _as_vectors(dqs, "dqs", 8)
    if d.ndim < 2:
        raise ValueError(f"dqs must have shape (..., K, 8); got {d.shape}")
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != d.shape[:-1]:
        raise ValueError(f"weights must have shape {d.shape[:-1]}; got {w.shape}")
    if not np.isfinite(w).all() or np.any(w < 0.0):
        raise ValueError("weights must be finite and >= 0")
    sign = np.where(np.sum(d[..., :1, :4] * d[..., :4], axis=-1) < 0.0, -1.0, 1.0)
    blended = np.sum((w * sign)[..., None] * d, axis=-2)
    return dq_normalize(blended)


# ---------------------------------------------------------------- averaging


def average_rotations(rotations: object, weights: object | None = None) -> np.ndarray:
    """Chordal L2 mean of rotations ([4]_, section 5.1).

    Parameters
    ----------
    rotations : array_like of shape (K, 3, 3)
    weights : array_like of shape (K,), optional
        Non-negative weights, not all zero (uniform by default).

    Returns
    -------
    ndarray of shape (3, 3)
        ``argmin_R sum_k w_k ||R - R_k||_F^2``: the projection of the weighted mean
        matrix onto SO(3).
    """
    r = _as_matrices(rotations, "rotations", 3, 3)
    if r.ndim != 3 or r.shape[0] == 0:
        raise ValueError(f"rotations must have shape (K, 3, 3) with K >= 1; got {r.shape}")
    if weights is None:
        w = np.ones(r.shape[0])
    else:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (r.shape[0],):
            raise ValueError(f"weights must have shape ({r.shape[0]},); got {w.shape}")
        if not np.isfinite(w).all() or np.any(w < 0.0) or w.sum() == 0.0:
            raise ValueError("weights must be finite, >= 0 and not all zero")
    return project_to_so3(np.einsum("k,kij->ij", w, r))
