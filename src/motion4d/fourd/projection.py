"""EWA projection of 3D Gaussians to the image plane, and spherical-harmonic colours.

Two interchangeable implementations of the projection (`project_gaussians`):
``"reference"`` is plain torch differentiated by autograd, the readable
specification; ``"fast"`` runs the same arithmetic in a numba kernel
(`motion4d.fourd._project_numba`) with a hand-written backward pass wrapped in a
`torch.autograd.Function`, which avoids the many small torch operations (and
their autograd nodes) that dominate the reference at 10^4 Gaussians.

References
----------
.. [1] B. Kerbl, G. Kopanas, T. Leimkuehler, G. Drettakis, "3D Gaussian Splatting
   for Real-Time Radiance Field Rendering", ACM Transactions on Graphics 42(4)
   (SIGGRAPH), 2023, section 4 (covariance from scale and rotation, projection).
.. [2] M. Zwicker, H. Pfister, J. van Baar, M. Gross, "EWA Splatting", IEEE
   Transactions on Visualization and Computer Graphics 8(3), 2002 (the local
   affine approximation of the perspective projection by its Jacobian).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import Tensor

__all__ = [
    "Projected",
    "RasterConfig",
    "covariance_3d",
    "eval_sh",
    "num_sh_bases",
    "project_covariances",
    "project_gaussians",
    "quat_to_rotmat",
]


@dataclass(frozen=True)
class RasterConfig:
    """Options of the Gaussian rasterizer (the constants of [1]_ by default).

    Parameters
    ----------
    near, far : float, default 0.01, 1e10
        Gaussians whose centre has camera depth outside ``(near, far)`` are culled.
    eps2d : float, default 0.3
        Isotropic variance (pixels^2) added to every projected covariance, the
        low-pass filter of [1]_.
    sigma_extent : float, default 3.0
        A Gaussian reaches the pixels whose Mahalanobis distance to its centre is
        at most `sigma_extent` (the 3-sigma ellipse); its bounding box selects tiles.
    alpha_min : float, default 1/255
        Contributions with a smaller alpha are skipped.
    alpha_max : float, default 0.99
        Alpha is clamped to this value (gradient zero where it clamps).
    transmittance_min : float, default 1e-4
        Early termination: a pixel stops at the first Gaussian that would bring
        its transmittance below this value (that Gaussian is not blended).
    frustum_margin : float, default 1.3
        The perspective Jacobian is evaluated with x/z, y/z clamped to this
        multiple of the image's half extent, as in [1]_.
    tile_size : int, default 8
        Tile side in pixels of the fast path (the result does not depend on it).
    """

    near: float = 0.01
    far: float = 1e10
    eps2d: float = 0.3
    sigma_extent: float = 3.0
    alpha_min: float = 1.0 / 255.0
    alpha_max: float = 0.99
    transmittance_min: float = 1e-4
    frustum_margin: float = 1.3
    tile_size: int = 8

    def __post_init__(self) -> None:
        if not 0.0 < self.near < self.far:
            raise ValueError(
                f"near and far must satisfy 0 < near < far; got {self.near}, {self.far}"
            )
        if self.eps2d < 0 or self.sigma_extent <= 0:
            raise ValueError(
                f"eps2d must be >= 0 and sigma_extent > 0; got {self.eps2d}, {self.sigma_extent}"
            )
        if not 0.0 <= self.alpha_min < self.alpha_max < 1.0:
            raise ValueError(
                "alpha_min and alpha_max must satisfy 0 <= alpha_min < alpha_max < 1; "
                f"got {self.alpha_min}, {self.alpha_max}"
            )
        if not 0.0 <= self.transmittance_min < 1.0:
            raise ValueError(f"transmittance_min must be in [0, 1); got {self.transmittance_min}")
        if self.frustum_margin <= 0:
            raise ValueError(f"frustum_margin must be > 0; got {self.frustum_margin}")
        if int(self.tile_size) != self.tile_size or not 1 <= self.tile_size <= 64:
            raise ValueError(f"tile_size must be an integer in [1, 64]; got {self.tile_size}")


class Projected(NamedTuple):
    """Gaussians projected to one camera.

    Attributes
    ----------
    means2d : Tensor of shape (N, 2)
        Pixel coordinates (x, y) of the centres; pixel (row i, column j) has its
        centre at (j + 0.5, i + 0.5).
    conics : Tensor of shape (N, 3)
        Upper triangle (a, b, c) of the inverse 2D covariance ``[[a, b], [b, c]]``.
    depths : Tensor of shape (N,)
        Camera-frame z of the centres.
    extents : Tensor of shape (N, 2)
        Half width and half height of the `sigma_extent` bounding box (no gradient).
    visible : Tensor of shape (N,), bool
        Survivors of near/far and frustum culling.
    """

    means2d: Tensor
    conics: Tensor
    depths: Tensor
    extents: Tensor
    visible: Tensor


def quat_to_rotmat(quats: Tensor) -> Tensor:
    """Rotation matrices of quaternions (w, x, y, z), normalised here.

    Parameters
    ----------
    quats : Tensor of shape (..., 4)

    Returns
    -------
    Tensor of shape (..., 3, 3)
    """
    q = quats / torch.linalg.vector_norm(quats, dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    rows = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )
    return torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2)


def covariance_3d(quats: Tensor, scales: Tensor) -> Tensor:
    """World covariance ``Sigma = R S S^T R^T`` of [1]_ (eq. 6).

    Parameters
    ----------
    quats : Tensor of shape (N, 4)
        Rotations (w, x, y, z).
    scales : Tensor of shape (N, 3)
        Standard deviations along the local axes (> 0).

    Returns
    -------
    Tensor of shape (N, 3, 3)
    """
    m = quat_to_rotmat(quats) * scales[..., None, :]
    return m @ m.transpose(-1, -2)


def project_gaussians(
    means: Tensor,
    quats: Tensor,
    scales: Tensor,
    viewmat: Tensor,
    K: Tensor,
    width: int,
    height: int,
    *,
    config: RasterConfig | None = None,
    backend: str = "fast",
) -> Projected:
    """Project 3D Gaussians with the EWA local affine approximation ([2]_, [1]_ eq. 5).

    Parameters
    ----------
    means : Tensor of shape (N, 3)
        World centres.
    quats : Tensor of shape (N, 4)
        Rotations (w, x, y, z).
    scales : Tensor of shape (N, 3)
        Standard deviations (> 0).
    viewmat : Tensor of shape (4, 4)
        World-to-camera transform, OpenCV axes (x right, y down, z forward).
    K : Tensor of shape (3, 3)
        Intrinsics.
    width, height : int
        Image size in pixels.
    config : RasterConfig, optional
        Culling and filter constants.
    backend : {"fast", "reference"}, default "fast"
        ``"fast"``: numba kernel with a hand-written backward (gradients reach
        `means`, `quats` and `scales`; when `viewmat` or `K` require gradients,
        or the tensors are not on the CPU, the reference is used instead).
        ``"reference"``: torch, differentiated by autograd. Both give the same
        values and gradients.

    Returns
    -------
    Projected

    Raises
    ------
    ValueError
        If `backend` is unknown.

    Notes
    -----
    The camera covariance is ``W Sigma W^T`` with ``W`` the rotation of `viewmat`;
    the 2D covariance is ``J W Sigma W^T J^T + eps2d I`` with the Jacobian ``J`` of
    the perspective map at the centre, ``[[fx/z, 0, -fx x/z^2], [0, fy/z, -fy y/z^2]]``.
    """
    cfg = config or RasterConfig()
    if backend not in ("fast", "reference"):
        raise ValueError(f"backend must be 'fast' or 'reference'; got {backend!r}")
    fast = (
        backend == "fast"
        and not (viewmat.requires_grad or K.requires_grad)
        and all(t.device.type == "cpu" for t in (means, quats, scales, viewmat, K))
    )
    if fast:
        return Projected(*_ProjectFast.apply(means, quats, scales, viewmat, K, width, height, cfg))
    return _project_reference(means, quats, scales, viewmat, K, width, height, cfg)


def _project_reference(
    means: Tensor,
    quats: Tensor,
    scales: Tensor,
    viewmat: Tensor,
    K: Tensor,
    width: int,
    height: int,
    cfg: RasterConfig,
) -> Projected:
    """The torch specification of `project_gaussians`."""
    return project_covariances(
        means, covariance_3d(quats, scales), viewmat, K, width, height, config=cfg
    )


def project_covariances(
    means: Tensor,
    covariances: Tensor,
    viewmat: Tensor,
    K: Tensor,
    width: int,
    height: int,
    *,
    config: RasterConfig | None = None,
) -> Projected:
    """`project_gaussians` for Gaussians given by world covariances (torch, autograd).

    For covariances that are not parametrised by a rotation and scales, such as the
    time slices of 4D Gaussians (`motion4d.fourd.gauss4d`).

    Parameters
    ----------
    means : Tensor of shape (N, 3)
    covariances : Tensor of shape (N, 3, 3)
        Symmetric positive semi-definite world covariances.
    viewmat, K, width, height, config
        As in `project_gaussians`.

    Returns
    -------
    Projected
    """
    cfg = config or RasterConfig()
    rot = viewmat[:3, :3]
    p = means @ rot.T + viewmat[:3, 3]
    x, y, z = p.unbind(-1)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    zs = torch.where(z > cfg.near, z, torch.full_like(z, 1.0))
    m = cfg.frustum_margin
    tx = zs * torch.clamp(x / zs, -m * cx / fx, m * (width - cx) / fx)
    ty = zs * torch.clamp(y / zs, -m * cy / fy, m * (height - cy) / fy)
    zero = torch.zeros_like(zs)
    jac = torch.stack(
        [
            torch.stack([fx / zs, zero, -fx * tx / (zs * zs)], dim=-1),
            torch.stack([zero, fy / zs, -fy * ty / (zs * zs)], dim=-1),
        ],
        dim=-2,
    )
    t = jac @ rot
    cov2d = t @ covariances @ t.transpose(-1, -2)
    a = cov2d[:, 0, 0] + cfg.eps2d
    b = cov2d[:, 0, 1]
    c = cov2d[:, 1, 1] + cfg.eps2d
    det = a * c - b * b
    good = det > 0
    det_safe = torch.where(good, det, torch.ones_like(det))
    conics = torch.stack([c / det_safe, -b / det_safe, a / det_safe], dim=-1)
    means2d = torch.stack([fx * x / zs + cx, fy * y / zs + cy], dim=-1)
    with torch.no_grad():
        extents = cfg.sigma_extent * torch.stack(
            [a.clamp_min(0).sqrt(), c.clamp_min(0).sqrt()], dim=-1
        )
        lo = means2d - extents
        hi = means2d + extents
        visible = (
            (z > cfg.near)
            & (z < cfg.far)
            & good
            & torch.isfinite(means2d).all(-1)
            & (hi[:, 0] >= 0)
            & (lo[:, 0] <= width)
            & (hi[:, 1] >= 0)
            & (lo[:, 1] <= height)
        )
    return Projected(means2d, conics, z, extents.detach(), visible)


def _np(t: Tensor, dtype: np.dtype) -> np.ndarray:
    return np.ascontiguousarray(t.detach().numpy(), dtype=dtype)


class _ProjectFast(torch.autograd.Function):
    """`project_gaussians` by the numba kernels; backward by `project_backward`."""

    @staticmethod
    def forward(  # type: ignore[override]
        ctx: Any,
        means: Tensor,
        quats: Tensor,
        scales: Tensor,
        viewmat: Tensor,
        K: Tensor,
        width: int,
        height: int,
        cfg: RasterConfig,
    ) -> tuple[Tensor, ...]:
        from motion4d.fourd import _project_numba as _pn

        dt = np.float64  # one compiled specialisation; float32 inputs are rounded back
        arrs = [_np(t, dt) for t in (means, quats, scales)]
        cam = [_np(t, np.float64) for t in (viewmat, K)]
        outs = _pn.project_forward(
            *arrs,
            *cam,
            int(width),
            int(height),
            cfg.near,
            cfg.far,
            cfg.eps2d,
            cfg.sigma_extent,
            cfg.frustum_margin,
        )
        ctx.arrays = (arrs, cam, int(width), int(height), cfg)
        ctx.dtype = means.dtype
        m2, con, dep, ext, vis = (torch.from_numpy(o) for o in outs)
        m2, con, dep, ext = (t.to(means.dtype) for t in (m2, con, dep, ext))
        ctx.mark_non_differentiable(ext, vis)
        return m2, con, dep, ext, vis

    @staticmethod
    def backward(  # type: ignore[override]
        ctx: Any, g_m2: Tensor, g_con: Tensor, g_dep: Tensor, _g_ext: Tensor, _g_vis: Tensor
    ) -> tuple[Tensor | None, ...]:
        from motion4d.fourd import _project_numba as _pn

        arrs, cam, width, height, cfg = ctx.arrays
        dt = arrs[0].dtype
        gm, gq, gs = _pn.project_backward(
            *arrs,
            *cam,
            width,
            height,
            cfg.near,
            cfg.eps2d,
            cfg.frustum_margin,
            _np(g_m2, dt),
            _np(g_con, dt),
            _np(g_dep, dt),
        )
        out = [torch.from_numpy(a).to(ctx.dtype) for a in (gm, gq, gs)]
        return (*out, None, None, None, None, None)


# Real spherical-harmonic basis constants (degree 0 to 3), as used by [1]_.
_C0 = 0.28209479177387814
_C1 = 0.4886025119029199
_C2 = (
    1.0925484305920792,
    -1.0925484305920792,
    0.31539156525252005,
    -1.0925484305920792,
    0.5462742152960396,
)
_C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)


def num_sh_bases(degree: int) -> int:
    """Number of SH coefficients per channel for `degree` (0 to 3): ``(degree + 1)^2``."""
    if degree not in (0, 1, 2, 3):
        raise ValueError(f"sh degree must be 0, 1, 2 or 3; got {degree}")
    return (degree + 1) ** 2


def eval_sh(sh: Tensor, dirs: Tensor | None = None) -> Tensor:
    """View-dependent colour from spherical-harmonic coefficients ([1]_, section 4).

    Parameters
    ----------
    sh : Tensor of shape (N, B, C)
        Coefficients; ``B = (degree + 1)^2`` with degree 0 to 3.
    dirs : Tensor of shape (N, 3), optional
        Unit viewing directions (camera centre to Gaussian); needed when B > 1.

    Returns
    -------
    Tensor of shape (N, C)
        ``max(sum_k Y_k(d) sh_k + 0.5, 0)``.
    """
    nb = sh.shape[1]
    if nb not in (1, 4, 9, 16):
        raise ValueError(f"sh must have 1, 4, 9 or 16 coefficients per channel; got {nb}")
    out = _C0 * sh[:, 0]
    if nb > 1:
        if dirs is None:
            raise ValueError("dirs is required for SH degree > 0")
        x, y, z = (d[:, None] for d in dirs.unbind(-1))
        out = out - _C1 * y * sh[:, 1] + _C1 * z * sh[:, 2] - _C1 * x * sh[:, 3]
        if nb > 4:
            xx, yy, zz, xy, yz, xz = x * x, y * y, z * z, x * y, y * z, x * z
            out = (
                out
                + _C2[0] * xy * sh[:, 4]
                + _C2[1] * yz * sh[:, 5]
                + _C2[2] * (2 * zz - xx - yy) * sh[:, 6]
                + _C2[3] * xz * sh[:, 7]
                + _C2[4] * (xx - yy) * sh[:, 8]
            )
            if nb > 9:
                out = (
                    out
                    + _C3[0] * y * (3 * xx - yy) * sh[:, 9]
                    + _C3[1] * xy * z * sh[:, 10]
                    + _C3[2] * y * (4 * zz - xx - yy) * sh[:, 11]
                    + _C3[3] * z * (2 * zz - 3 * xx - 3 * yy) * sh[:, 12]
                    + _C3[4] * x * (4 * zz - xx - yy) * sh[:, 13]
                    + _C3[5] * z * (xx - yy) * sh[:, 14]
                    + _C3[6] * x * (xx - 3 * yy) * sh[:, 15]
                )
    return torch.clamp_min(out + 0.5, 0.0)
