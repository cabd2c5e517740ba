"""3D displacements of points from the optical flow of the cameras that see them.

Scene flow from optical flow (Vedula et al. [1]_, section 4): a point ``X`` seen at pixel
``p = pi_a(X)`` of a camera at one time moves by ``d`` to the next time; where camera
``b`` (the same camera, or the same one moved) sees it, ``pi_b(X + d) = p + w(p)`` with
``w`` the optical flow between the two images. Linearised at ``X``,
``J_b(X) d = p + w(p) - pi_b(X)`` with ``J_b`` the 2 x 3 Jacobian of the projection,
two equations per camera, so two cameras fix the three unknowns; every camera that sees
the point adds its two rows to a least-squares system solved per point, with Huber
weights (iteratively reweighted) against wrong flow at motion boundaries and a small
damping so that one camera gives the smallest displacement that explains its flow.

Visibility: a point counts in a camera when it projects inside the image where the flow
is reliable (finite: the caller masks occlusions, e.g. with the forward-backward check
`motion4d.flow.occlusion_mask`) and lies on the visible surface, its depth within
`depth_tol` of the depth rendered at its pixel.

`motion4d.fourd.dynamic3d` starts each later time from these displacements of the
previous time's centres, where Luiten et al. extrapolate with constant velocity.

References
----------
.. [1] S. Vedula, S. Baker, P. Rander, R. Collins, T. Kanade, "Three-Dimensional Scene
   Flow", IEEE TPAMI 27(3), 2005.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.ndimage import map_coordinates

from motion4d._validate import check_points, check_positive
from motion4d.types import Camera

__all__ = ["lift_flow"]


def _project(camera: Camera, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels (N, 2) (pixel j's centre at j + 0.5), depths (N,), Jacobians (N, 2, 3)."""
    cam = points @ camera.R.T + camera.t
    z = cam[:, 2]
    zs = np.where(z > 1e-12, z, np.nan)
    fx, fy = camera.K[0, 0], camera.K[1, 1]
    uv = np.column_stack(
        [fx * cam[:, 0] / zs + camera.K[0, 2], fy * cam[:, 1] / zs + camera.K[1, 2]]
    )
    jac_cam = np.zeros((len(points), 2, 3))
    jac_cam[:, 0, 0] = fx / zs
    jac_cam[:, 0, 2] = -fx * cam[:, 0] / zs**2
    jac_cam[:, 1, 1] = fy / zs
    jac_cam[:, 1, 2] = -fy * cam[:, 1] / zs**2
    return uv, z, jac_cam @ camera.R


def _sample(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples of an (H, W) or (H, W, C) array at pixel positions (NaN outside)."""
    coords = np.nan_to_num(np.stack([uv[:, 1] - 0.5, uv[:, 0] - 0.5]), nan=-1e6)
    chans = image[..., None] if image.ndim == 2 else image
    out = np.stack(
        [
            map_coordinates(chans[..., c], coords, order=1, cval=np.nan)
            for c in range(chans.shape[2])
        ],
        axis=-1,
    )
    return out[:, 0] if image.ndim == 2 else out


def lift_flow(
    points: np.ndarray,
    cameras_from: Sequence[Camera],
    cameras_to: Sequence[Camera],
    flows: np.ndarray,
    *,
    depths: np.ndarray | None = None,
    depth_tol: float | np.ndarray = np.inf,
    huber: float = 1.0,
    damping: float = 1e-3,
    iterations: int = 3,
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares 3D displacement of each point from the flow of every camera ([1]_).

    Parameters
    ----------
    points : ndarray of shape (N, 3)
        World positions at the first time.
    cameras_from, cameras_to : sequence of Camera
        Camera c at the first and at the second time (the same camera when fixed).
    flows : ndarray of shape (C, H, W, 2)
        Optical flow of camera c from the first to the second image (u = dx, v = dy);
        NaN where unreliable.
    depths : ndarray of shape (C, H, W), optional
        Depth of the visible surface in each camera at the first time (rendered); a
        point counts in camera c only within `depth_tol` of it. None: every point that
        projects inside the image counts.
    depth_tol : float or ndarray of shape (N,), default inf
        World units.
    huber : float, default 1.0
        Huber threshold of the reprojection residuals, pixels.
    damping : float, default 1e-3
        Tikhonov weight relative to the mean of each point's normal-matrix diagonal.
    iterations : int, default 3
        Reweighted least-squares passes.

    Returns
    -------
    displacement : ndarray of shape (N, 3)
        Zero where no camera sees the point.
    observed : ndarray of shape (N,), bool
        Seen by at least one camera.
    """
    pts = check_points(points, "points", dim=3).astype(np.float64)
    fl = np.asarray(flows, dtype=np.float64)
    if fl.ndim != 4 or fl.shape[3] != 2:
        raise ValueError(f"flows must have shape (C, H, W, 2); got {fl.shape}")
    if not len(cameras_from) == len(cameras_to) == len(fl):
        raise ValueError(
            f"need one camera pair per flow ({len(fl)}); got {len(cameras_from)} and "
            f"{len(cameras_to)}"
        )
    if depths is not None and np.shape(depths) != fl.shape[:3]:
        raise ValueError(f"depths must have shape {fl.shape[:3]}; got {np.shape(depths)}")
    check_positive(huber, "huber")
    check_positive(damping, "damping", allow_zero=True)
    n = len(pts)
    tol = np.broadcast_to(np.asarray(depth_tol, dtype=np.float64), (n,))
    jacs, resid, valid = [], [], []
    for c, (ca, cb) in enumerate(zip(cameras_from, cameras_to, strict=True)):
        uv_a, z_a, _ = _project(ca, pts)
        uv_b, _, jac = _project(cb, pts)
        w = _sample(fl[c], uv_a)
        ok = np.isfinite(w).all(axis=1) & np.isfinite(uv_b).all(axis=1) & (z_a > 0)
        if depths is not None:
            surface = _sample(np.asarray(depths[c], dtype=np.float64), uv_a)
            ok &= np.isfinite(surface) & (z_a <= surface + tol)
        r = uv_a + w - uv_b
        jacs.append(np.where(ok[:, None, None], jac, 0.0))
        resid.append(np.where(ok[:, None], r, 0.0))
        valid.append(ok)
    jac = np.stack(jacs, axis=1)  # (N, C, 2, 3)
    res = np.stack(resid, axis=1)  # (N, C, 2)
    ok = np.stack(valid, axis=1).astype(np.float64)  # (N, C)
    disp = np.zeros((n, 3))
    weights = ok.copy()
    eye = np.eye(3)
    for _ in range(max(int(iterations), 1)):
        wj = weights[..., None, None] * jac
        a = np.einsum("ncki,nckj->nij", wj, jac)
        b = np.einsum("ncki,nck->ni", wj, res)
        lam = damping * np.trace(a, axis1=1, axis2=2) / 3 + 1e-12
        disp = np.linalg.solve(a + lam[:, None, None] * eye, b[..., None])[..., 0]
        err = np.linalg.norm(res - np.einsum("ncij,nj->nci", jac, disp), axis=-1)
        weights = ok * np.minimum(1.0, huber / np.maximum(err, 1e-12))
    observed = ok.any(axis=1)
    disp[~observed] = 0.0
    return disp, observed
