"""Numba kernels of the fast projection: EWA forward and its hand-written backward.

They compute exactly what the torch specification `motion4d.fourd.projection`
computes (``_project_reference``), one Gaussian per loop iteration, in float64
scalars: covariance ``R S S^T R^T`` from the normalised quaternion and the scales
([1]_ eq. 6), the perspective Jacobian at the (frustum-clamped) centre, the 2D
covariance ``J W Sigma W^T J^T + eps2d I`` ([2]_, [1]_ eq. 5), its inverse (the
conic), the 3-sigma extents and the culling flags. The backward pass is the chain
rule through the same steps in reverse; it reproduces what autograd gives the
reference (including the clamp and near-plane branches), so the two are
interchangeable under `torch.autograd.grad`.

References
----------
.. [1] B. Kerbl, G. Kopanas, T. Leimkuehler, G. Drettakis, "3D Gaussian Splatting
   for Real-Time Radiance Field Rendering", ACM Transactions on Graphics 42(4), 2023.
.. [2] M. Zwicker, H. Pfister, J. van Baar, M. Gross, "EWA Splatting", IEEE
   Transactions on Visualization and Computer Graphics 8(3), 2002.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# The Gaussians are split into this many equal chunks, one parallel task each.
_CHUNKS = 16


@njit(cache=True, inline="always")
def _rotmat(qw, qx, qy, qz):  # pragma: no cover - numba
    """Rotation of the unit quaternion (w, x, y, z), row-major 9-tuple."""
    return (
        1.0 - 2.0 * (qy * qy + qz * qz),
        2.0 * (qx * qy - qw * qz),
        2.0 * (qx * qz + qw * qy),
        2.0 * (qx * qy + qw * qz),
        1.0 - 2.0 * (qx * qx + qz * qz),
        2.0 * (qy * qz - qw * qx),
        2.0 * (qx * qz - qw * qy),
        2.0 * (qy * qz + qw * qx),
        1.0 - 2.0 * (qx * qx + qy * qy),
    )


@njit(cache=True, inline="always")
def _jacobian_view(view, fx, fy, zs, tx, ty, t0, t1):  # pragma: no cover - numba
    """Rows t0, t1 of T = J W: perspective Jacobian at the clamped centre, view rotation W."""
    j00, j02 = fx / zs, -fx * tx / (zs * zs)
    j11, j12 = fy / zs, -fy * ty / (zs * zs)
    for k in range(3):
        t0[k] = j00 * view[0, k] + j02 * view[2, k]
        t1[k] = j11 * view[1, k] + j12 * view[2, k]


@njit(parallel=True, cache=True)
def project_forward(
    means, quats, scales, view, K, width, height, near, far, eps2d, sigma_extent, margin
):  # pragma: no cover - numba
    """Per Gaussian: means2d (N, 2), conics (N, 3), depths (N,), extents (N, 2), visible (N,)."""
    n = means.shape[0]
    dt = means.dtype
    means2d = np.empty((n, 2), dtype=dt)
    conics = np.empty((n, 3), dtype=dt)
    depths = np.empty(n, dtype=dt)
    extents = np.empty((n, 2), dtype=dt)
    visible = np.zeros(n, dtype=np.bool_)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    lox, hix = -margin * cx / fx, margin * (width - cx) / fx
    loy, hiy = -margin * cy / fy, margin * (height - cy) / fy
    for chunk in prange(_CHUNKS):
        scratch = np.empty(12)  # one allocation per chunk, not per Gaussian
        t0, t1, u0, u1 = scratch[0:3], scratch[3:6], scratch[6:9], scratch[9:12]
        for g in range(chunk * n // _CHUNKS, (chunk + 1) * n // _CHUNKS):
            _forward_one(
                g,
                means,
                quats,
                scales,
                view,
                fx,
                fy,
                cx,
                cy,
                lox,
                hix,
                loy,
                hiy,
                width,
                height,
                near,
                far,
                eps2d,
                sigma_extent,
                t0,
                t1,
                u0,
                u1,
                means2d,
                conics,
                depths,
                extents,
                visible,
            )
    return means2d, conics, depths, extents, visible


@njit(cache=True, inline="always")
def _forward_one(
    g,
    means,
    quats,
    scales,
    view,
    fx,
    fy,
    cx,
    cy,
    lox,
    hix,
    loy,
    hiy,
    width,
    height,
    near,
    far,
    eps2d,
    sigma_extent,
    t0,
    t1,
    u0,
    u1,
    means2d,
    conics,
    depths,
    extents,
    visible,
):  # pragma: no cover - numba
    """Project Gaussian g into the output arrays (t0, t1, u0, u1: scratch of 3)."""
    m0, m1, m2 = means[g, 0], means[g, 1], means[g, 2]
    x = view[0, 0] * m0 + view[0, 1] * m1 + view[0, 2] * m2 + view[0, 3]
    y = view[1, 0] * m0 + view[1, 1] * m1 + view[1, 2] * m2 + view[1, 3]
    z = view[2, 0] * m0 + view[2, 1] * m1 + view[2, 2] * m2 + view[2, 3]
    zs = z if z > near else 1.0
    tx = zs * min(max(x / zs, lox), hix)
    ty = zs * min(max(y / zs, loy), hiy)
    _jacobian_view(view, fx, fy, zs, tx, ty, t0, t1)
    qw, qx, qy, qz = quats[g, 0], quats[g, 1], quats[g, 2], quats[g, 3]
    qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    r = _rotmat(qw / qn, qx / qn, qy / qn, qz / qn)
    # U = T M (2 x 3) with M = R_q diag(s); cov2d = U U^T
    for j in range(3):
        s = scales[g, j]
        u0[j] = (t0[0] * r[j] + t0[1] * r[3 + j] + t0[2] * r[6 + j]) * s
        u1[j] = (t1[0] * r[j] + t1[1] * r[3 + j] + t1[2] * r[6 + j]) * s
    a = u0[0] * u0[0] + u0[1] * u0[1] + u0[2] * u0[2] + eps2d
    b = u0[0] * u1[0] + u0[1] * u1[1] + u0[2] * u1[2]
    c = u1[0] * u1[0] + u1[1] * u1[1] + u1[2] * u1[2] + eps2d
    det = a * c - b * b
    good = det > 0.0
    ds = det if good else 1.0
    conics[g, 0] = c / ds
    conics[g, 1] = -b / ds
    conics[g, 2] = a / ds
    mx = fx * x / zs + cx
    my = fy * y / zs + cy
    means2d[g, 0] = mx
    means2d[g, 1] = my
    depths[g] = z
    ex = sigma_extent * math.sqrt(max(a, 0.0))
    ey = sigma_extent * math.sqrt(max(c, 0.0))
    extents[g, 0] = ex
    extents[g, 1] = ey
    visible[g] = (
        z > near
        and z < far
        and good
        and math.isfinite(mx)
        and math.isfinite(my)
        and mx + ex >= 0.0
        and mx - ex <= width
        and my + ey >= 0.0
        and my - ey <= height
    )


@njit(parallel=True, cache=True)
def project_backward(
    means, quats, scales, view, K, width, height, near, eps2d, margin, g_means2d, g_conics, g_depths
):  # pragma: no cover - numba
    """Gradients of means (N, 3), quats (N, 4), scales (N, 3) from the output gradients."""
    n = means.shape[0]
    dt = means.dtype
    g_means = np.zeros((n, 3), dtype=dt)
    g_quats = np.zeros((n, 4), dtype=dt)
    g_scales = np.zeros((n, 3), dtype=dt)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    lox, hix = -margin * cx / fx, margin * (width - cx) / fx
    loy, hiy = -margin * cy / fy, margin * (height - cy) / fy
    for chunk in prange(_CHUNKS):
        scratch = np.empty(64)  # one allocation per chunk, not per Gaussian
        for g in range(chunk * n // _CHUNKS, (chunk + 1) * n // _CHUNKS):
            _backward_one(
                g,
                means,
                quats,
                scales,
                view,
                fx,
                fy,
                lox,
                hix,
                loy,
                hiy,
                near,
                eps2d,
                g_means2d,
                g_conics,
                g_depths,
                scratch,
                g_means,
                g_quats,
                g_scales,
            )
    return g_means, g_quats, g_scales


@njit(cache=True, inline="always")
def _backward_one(
    g,
    means,
    quats,
    scales,
    view,
    fx,
    fy,
    lox,
    hix,
    loy,
    hiy,
    near,
    eps2d,
    g_means2d,
    g_conics,
    g_depths,
    scratch,
    g_means,
    g_quats,
    g_scales,
):  # pragma: no cover - numba
    """Chain rule for Gaussian g (scratch: 64 floats of workspace)."""
    t0, t1, st0, st1 = scratch[0:3], scratch[3:6], scratch[6:9], scratch[9:12]
    gt0, gt1, gr = scratch[12:15], scratch[15:18], scratch[18:27]
    mm, sig, gsig = scratch[27:36], scratch[36:45], scratch[45:54]  # 3 x 3, row-major
    gu, gv = g_means2d[g, 0], g_means2d[g, 1]
    gq0, gq1, gq2 = g_conics[g, 0], g_conics[g, 1], g_conics[g, 2]
    gz_out = g_depths[g]
    if gu == 0.0 and gv == 0.0 and gq0 == 0.0 and gq1 == 0.0 and gq2 == 0.0:
        if gz_out == 0.0:
            return
    # ---- recompute the forward quantities
    m0, m1, m2 = means[g, 0], means[g, 1], means[g, 2]
    x = view[0, 0] * m0 + view[0, 1] * m1 + view[0, 2] * m2 + view[0, 3]
    y = view[1, 0] * m0 + view[1, 1] * m1 + view[1, 2] * m2 + view[1, 3]
    z = view[2, 0] * m0 + view[2, 1] * m1 + view[2, 2] * m2 + view[2, 3]
    zs = z if z > near else 1.0
    ux, uy = x / zs, y / zs
    clampx = ux < lox or ux > hix
    clampy = uy < loy or uy > hiy
    limx = lox if ux < lox else hix
    limy = loy if uy < loy else hiy
    tx = zs * min(max(ux, lox), hix)
    ty = zs * min(max(uy, loy), hiy)
    _jacobian_view(view, fx, fy, zs, tx, ty, t0, t1)
    qw, qx, qy, qz = quats[g, 0], quats[g, 1], quats[g, 2], quats[g, 3]
    qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w_, x_, y_, z_ = qw / qn, qx / qn, qy / qn, qz / qn
    r = _rotmat(w_, x_, y_, z_)
    for i in range(3):
        for j in range(3):
            mm[3 * i + j] = r[3 * i + j] * scales[g, j]
    for i in range(3):
        for j in range(3):
            sig[3 * i + j] = (
                mm[3 * i] * mm[3 * j]
                + mm[3 * i + 1] * mm[3 * j + 1]
                + mm[3 * i + 2] * mm[3 * j + 2]
            )
    for i in range(3):
        st0[i] = sig[3 * i] * t0[0] + sig[3 * i + 1] * t0[1] + sig[3 * i + 2] * t0[2]
        st1[i] = sig[3 * i] * t1[0] + sig[3 * i + 1] * t1[1] + sig[3 * i + 2] * t1[2]
    a = t0[0] * st0[0] + t0[1] * st0[1] + t0[2] * st0[2] + eps2d
    b = t0[0] * st1[0] + t0[1] * st1[1] + t0[2] * st1[2]
    c = t1[0] * st1[0] + t1[1] * st1[1] + t1[2] * st1[2] + eps2d
    det = a * c - b * b
    # ---- conic (c, -b, a) / det -> 2D covariance entries
    if det > 0.0:
        inv = 1.0 / det
        inv2 = inv * inv
        ga = -gq0 * c * c * inv2 + gq1 * b * c * inv2 + gq2 * (inv - a * c * inv2)
        gb = 2.0 * gq0 * b * c * inv2 - gq1 * (inv + 2.0 * b * b * inv2) + 2.0 * gq2 * a * b * inv2
        gc = gq0 * (inv - c * a * inv2) + gq1 * a * b * inv2 - gq2 * a * a * inv2
    else:
        ga, gb, gc = gq2, -gq1, gq0
    # ---- cov00 = T0 S T0, cov01 = T0 S T1, cov11 = T1 S T1
    for k in range(3):
        gt0[k] = 2.0 * ga * st0[k] + gb * st1[k]
        gt1[k] = gb * st0[k] + 2.0 * gc * st1[k]
    for i in range(3):
        for j in range(3):
            gsig[3 * i + j] = (
                ga * t0[i] * t0[j] + 0.5 * gb * (t0[i] * t1[j] + t1[i] * t0[j]) + gc * t1[i] * t1[j]
            )
    # ---- Sigma = M M^T -> dM = 2 gSigma M
    for j in range(3):
        gs = 0.0
        for i in range(3):
            gm = 2.0 * (
                gsig[3 * i] * mm[j] + gsig[3 * i + 1] * mm[3 + j] + gsig[3 * i + 2] * mm[6 + j]
            )
            gs += gm * r[3 * i + j]
            gr[3 * i + j] = gm * scales[g, j]
        g_scales[g, j] = gs
    # ---- rotation matrix -> unit quaternion -> raw quaternion
    dw = 2.0 * (-z_ * gr[1] + y_ * gr[2] + z_ * gr[3] - x_ * gr[5] - y_ * gr[6] + x_ * gr[7])
    dx = 2.0 * (
        y_ * gr[1]
        + z_ * gr[2]
        + y_ * gr[3]
        - 2.0 * x_ * gr[4]
        - w_ * gr[5]
        + z_ * gr[6]
        + w_ * gr[7]
        - 2.0 * x_ * gr[8]
    )
    dy = 2.0 * (
        -2.0 * y_ * gr[0]
        + x_ * gr[1]
        + w_ * gr[2]
        + x_ * gr[3]
        + z_ * gr[5]
        - w_ * gr[6]
        + z_ * gr[7]
        - 2.0 * y_ * gr[8]
    )
    dz = 2.0 * (
        -2.0 * z_ * gr[0]
        - w_ * gr[1]
        + x_ * gr[2]
        + w_ * gr[3]
        - 2.0 * z_ * gr[4]
        + y_ * gr[5]
        + x_ * gr[6]
        + y_ * gr[7]
    )
    dot = w_ * dw + x_ * dx + y_ * dy + z_ * dz
    g_quats[g, 0] = (dw - w_ * dot) / qn
    g_quats[g, 1] = (dx - x_ * dot) / qn
    g_quats[g, 2] = (dy - y_ * dot) / qn
    g_quats[g, 3] = (dz - z_ * dot) / qn
    # ---- T = J W -> J -> (zs, tx, ty) -> camera point
    gj00 = gt0[0] * view[0, 0] + gt0[1] * view[0, 1] + gt0[2] * view[0, 2]
    gj02 = gt0[0] * view[2, 0] + gt0[1] * view[2, 1] + gt0[2] * view[2, 2]
    gj11 = gt1[0] * view[1, 0] + gt1[1] * view[1, 1] + gt1[2] * view[1, 2]
    gj12 = gt1[0] * view[2, 0] + gt1[1] * view[2, 1] + gt1[2] * view[2, 2]
    z2 = zs * zs
    gzs = -gj00 * fx / z2 + gj02 * 2.0 * fx * tx / (z2 * zs)
    gzs += -gj11 * fy / z2 + gj12 * 2.0 * fy * ty / (z2 * zs)
    gtx = -gj02 * fx / z2
    gty = -gj12 * fy / z2
    gx = gu * fx / zs
    gy = gv * fy / zs
    gzs += -gu * fx * x / z2 - gv * fy * y / z2
    if clampx:
        gzs += gtx * limx
    else:
        gx += gtx
    if clampy:
        gzs += gty * limy
    else:
        gy += gty
    gz = gz_out + (gzs if z > near else 0.0)
    for k in range(3):
        g_means[g, k] = view[0, k] * gx + view[1, k] * gy + view[2, k] * gz
