"""Global alignment of per-frame point maps: camera poses and one point cloud from depth.

The step after a 4D foundation model (DUSt3R [1]_, MonST3R [2]_): each frame comes with a
depth map (from a network, a depth sensor or a renderer) that lifts its pixels to a point
map in that camera's frame. Pixel correspondences between frames (optical flow) say which
points are the same surface point, so the world poses that make corresponding points
coincide are the camera motion. Moving objects break that assumption: their points are left
out with static masks (motion4d.segment, or any mask), as MonST3R does for dynamic scenes.

Objective (DUSt3R's global alignment, with the correspondences given by flow):

    min over (R_i, t_i, s_i)
        sum_(i,j) sum_p  w_p rho(|| s_i R_i X_i(p) + t_i - s_j R_j X_j(q_p) ||^2)

where X_i(p) = D_i(p) K_i^-1 [p, 1] is the point map of frame i at pixel p, q_p = p + F_ij(p)
its correspondence in frame j, w_p = C_i(p) C_j(q_p) the product of the depth confidences,
(R_i, t_i) camera-to-world, s_i a per-frame scale (fixed to 1 for metric depth) and rho a
robust loss (DUSt3R takes the distance itself, rho(r^2) = r; scipy's soft L1 here). Frame 0
fixes the gauge (R_0 = I, t_0 = 0, s_0 = 1). It is initialised by chaining the closed-form
weighted similarities between consecutive frames (Umeyama [3]_) and refined jointly with
scipy's trust-region least squares, with a sparse Jacobian (each residual touches two frames).

Pixel convention: pixel (row i, column j) has its centre at (x, y) = (j + 0.5, i + 0.5), the
convention of `motion4d.synth` and of flow fields (a flow vector moves that centre).

References
----------
.. [1] S. Wang, V. Leroy, Y. Cabon, B. Chidlovskii, J. Revaud, "DUSt3R: Geometric 3D Vision
   Made Easy", CVPR 2024 (section 3.4, global alignment).
.. [2] J. Zhang, C. Herrmann, J. Hur, et al., "MonST3R: A Simple Approach for Estimating
   Geometry in the Presence of Motion", ICLR 2025.
.. [3] S. Umeyama, "Least-squares estimation of transformation parameters between two point
   patterns", IEEE TPAMI 13(4), 1991.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from motion4d._validate import check_choice, check_int, check_positive
from motion4d.geometry.rotations import so3_exp, so3_log

__all__ = [
    "PointMapAlignment",
    "align_pointmaps",
    "fit_similarity",
    "pointmap_correspondences",
    "pointmap_from_depth",
]


def fit_similarity(
    source: np.ndarray,
    target: np.ndarray,
    weights: np.ndarray | None = None,
    *,
    scale: bool = True,
) -> tuple[float, np.ndarray, np.ndarray]:
    """Weighted least-squares similarity ``target ~ s R source + t`` (Umeyama [3]_).

    Parameters
    ----------
    source, target : ndarray of shape (N, 3)
        Corresponding points (N >= 3, not all collinear).
    weights : ndarray of shape (N,), optional
        Non-negative weights (default 1).
    scale : bool, default True
        Estimate the scale; False fits a rigid motion (s = 1).

    Returns
    -------
    s : float
    R : ndarray of shape (3, 3)
        A rotation (det +1).
    t : ndarray of shape (3,)

    Raises
    ------
    ValueError
        On mismatched shapes, fewer than 3 points, non-finite values or weights that sum
        to zero.
    """
    x = np.asarray(source, dtype=np.float64)
    y = np.asarray(target, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3 or len(x) < 3:
        raise ValueError(f"source and target must both be (N >= 3, 3); got {x.shape}, {y.shape}")
    w = np.ones(len(x)) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (len(x),) or np.any(w < 0):
        raise ValueError(f"weights must be non-negative with shape ({len(x)},); got {w.shape}")
    if not (np.isfinite(x).all() and np.isfinite(y).all() and np.isfinite(w).all()):
        raise ValueError("source, target and weights must be finite")
    total = w.sum()
    if total <= 0:
        raise ValueError("weights sum to zero")
    w = w / total
    mx, my = w @ x, w @ y
    xc, yc = x - mx, y - my
    cov = (yc * w[:, None]).T @ xc
    u, d, vt = np.linalg.svd(cov)
    fix = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        fix[2, 2] = -1.0
    rot = u @ fix @ vt
    s = 1.0
    if scale:
        var_x = float(w @ (xc**2).sum(axis=1))
        s = float(np.sum(d * np.diag(fix)) / var_x) if var_x > 0 else 1.0
    return s, rot, my - s * rot @ mx


def pointmap_from_depth(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Lift a depth map (camera z) to a point map in the camera frame (OpenCV axes).

    Parameters
    ----------
    depth : ndarray of shape (H, W)
        Camera-frame z; non-positive or non-finite values give NaN points.
    K : ndarray of shape (3, 3)

    Returns
    -------
    ndarray of shape (H, W, 3), float64
    """
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise ValueError(f"depth must have shape (H, W); got {d.shape}")
    h, w = d.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    pix = np.stack([xs + 0.5, ys + 0.5, np.ones_like(xs)], axis=-1)
    rays = pix @ np.linalg.inv(np.asarray(K, dtype=np.float64)).T
    d = np.where(np.isfinite(d) & (d > 0), d, np.nan)
    return rays * d[..., None]


def _bilinear(
    image: np.ndarray, x: np.ndarray, y: np.ndarray, *, max_ratio: float | None = None
) -> np.ndarray:
    """Sample (H, W[, C]) at continuous pixel coordinates (centres at +0.5); NaN outside.

    With `max_ratio`, a sample whose four neighbours' last channel (the depth of a point
    map) differ by more than that ratio is NaN: interpolating across a depth edge would
    invent a point between the foreground and the background.
    """
    h, w = image.shape[:2]
    gx, gy = x - 0.5, y - 0.5
    inside = (gx >= 0) & (gy >= 0) & (gx <= w - 1) & (gy <= h - 1)
    x0 = np.clip(np.floor(gx).astype(int), 0, w - 2)
    y0 = np.clip(np.floor(gy).astype(int), 0, h - 2)
    fx, fy = gx - x0, gy - y0
    corners = [image[y0, x0], image[y0, x0 + 1], image[y0 + 1, x0], image[y0 + 1, x0 + 1]]
    if image.ndim == 3:
        fx, fy = fx[:, None], fy[:, None]
    out = (
        corners[0] * (1 - fx) * (1 - fy)
        + corners[1] * fx * (1 - fy)
        + corners[2] * (1 - fx) * fy
        + corners[3] * fx * fy
    )
    out = np.asarray(out, dtype=np.float64)
    out[~inside] = np.nan
    if max_ratio is not None:
        z = np.stack([c[:, -1] if image.ndim == 3 else c for c in corners])
        with np.errstate(invalid="ignore", divide="ignore"):
            edge = ~(z.max(axis=0) <= max_ratio * z.min(axis=0))
        out[edge] = np.nan
    return out


def pointmap_correspondences(
    points_i: np.ndarray,
    points_j: np.ndarray,
    flow: np.ndarray,
    *,
    mask_i: np.ndarray | None = None,
    mask_j: np.ndarray | None = None,
    conf_i: np.ndarray | None = None,
    conf_j: np.ndarray | None = None,
    stride: int = 4,
    max_depth_ratio: float = 1.05,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Corresponding 3D points of two point maps, linked by the flow from frame i to j.

    Pixels of frame i on a grid of `stride` are moved by `flow`; the point map of frame j
    is sampled bilinearly there. Pixels outside `mask_i`, landing outside `mask_j` (nearest
    pixel) or outside the image, with missing points, or where frame j's four neighbours
    straddle a depth edge (depths differing by more than `max_depth_ratio`), are dropped.

    Returns
    -------
    X_i, X_j : ndarray of shape (M, 3)
        Camera-frame points of frame i and of frame j.
    weights : ndarray of shape (M,)
        ``conf_i(p) conf_j(q)`` (1 without confidences).
    """
    h, w = flow.shape[:2]
    ys, xs = np.mgrid[stride // 2 : h : stride, stride // 2 : w : stride]
    ys, xs = ys.ravel(), xs.ravel()
    keep = np.ones(len(xs), bool) if mask_i is None else np.asarray(mask_i, bool)[ys, xs]
    ys, xs = ys[keep], xs[keep]
    f = flow[ys, xs].astype(np.float64)
    qx, qy = xs + 0.5 + f[:, 0], ys + 0.5 + f[:, 1]
    xi = points_i[ys, xs]
    xj = _bilinear(points_j, qx, qy, max_ratio=max_depth_ratio)
    ok = np.isfinite(xi).all(axis=1) & np.isfinite(xj).all(axis=1)
    if mask_j is not None:
        cj = np.clip(np.floor(qx).astype(int), 0, w - 1)
        rj = np.clip(np.floor(qy).astype(int), 0, h - 1)
        ok &= np.asarray(mask_j, bool)[rj, cj]
    weight = np.ones(len(xs))
    if conf_i is not None:
        weight = weight * np.asarray(conf_i, np.float64)[ys, xs]
    if conf_j is not None:
        weight = weight * np.nan_to_num(_bilinear(np.asarray(conf_j, np.float64), qx, qy))
    ok &= np.isfinite(weight) & (weight > 0)
    return xi[ok], xj[ok], weight[ok]


@dataclass(frozen=True)
class PointMapAlignment:
    """Result of `align_pointmaps`.

    Attributes
    ----------
    c2w : ndarray of shape (T, 4, 4)
        Camera-to-world poses (OpenCV axes), frame 0 the identity.
    scales : ndarray of shape (T,)
        Per-frame depth scales (all 1 with ``scale=False``).
    points : ndarray of shape (N, 3)
        The fused static point cloud in the world frame (the correspondences' midpoints).
    rms : float
        Weighted RMS distance between corresponding points after alignment.
    pairs : int
        Frame pairs used.
    """

    c2w: np.ndarray
    scales: np.ndarray
    points: np.ndarray
    rms: float
    pairs: int


def _check_stack(name: str, arr: object, shape: tuple[int, ...], dtype=np.float64) -> np.ndarray:
    a = np.asarray(arr, dtype=dtype)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}; got {a.shape}")
    return a


def align_pointmaps(
    depths: np.ndarray,
    K: np.ndarray,
    flows: Mapping[tuple[int, int], np.ndarray] | Sequence[np.ndarray],
    *,
    static_masks: np.ndarray | None = None,
    confidences: np.ndarray | None = None,
    scale: bool = False,
    loss: str = "soft_l1",
    stride: int = 4,
    max_points_per_pair: int = 2000,
    seed: int = 0,
) -> PointMapAlignment:
    """Recover camera poses and a consistent point cloud from per-frame depth maps.

    Parameters
    ----------
    depths : ndarray of shape (T, H, W)
        Depth (camera z) of each frame, T >= 2; NaN or <= 0 where unknown.
    K : ndarray of shape (3, 3) or (T, 3, 3)
        Intrinsics.
    flows : sequence of T - 1 arrays (H, W, 2), or mapping ``(i, j) -> (H, W, 2)``
        Optical flow from frame i to frame j (a sequence gives consecutive pairs). Use
        motion4d.flow on the video, or ground truth.
    static_masks : ndarray of shape (T, H, W) bool, optional
        True on the static background; moving pixels are left out (MonST3R). Without
        masks every pixel counts, and moving objects bias the poses.
    confidences : ndarray of shape (T, H, W), optional
        Depth confidences (> 0), as a depth network gives them; default 1.
    scale : bool, default False
        Estimate a scale per frame (for relative depth, e.g. from a monocular network).
    loss : {"soft_l1", "linear", "huber", "cauchy"}, default "soft_l1"
        scipy's loss on the residuals. DUSt3R minimises the weighted distance, not its
        square; "soft_l1" behaves like it for large residuals (pixels occluded in the other
        frame, flow errors) and like the squares near the solution; "linear" is the plain
        weighted least squares, which occlusions bias.
    stride : int, default 4
        Pixel grid step of the correspondences.
    max_points_per_pair : int, default 2000
        Correspondences kept per pair (a random subset, `seed`).
    seed : int, default 0

    Returns
    -------
    PointMapAlignment

    Raises
    ------
    ValueError
        Wrong shapes, NaN flows or negative confidences, fewer than 2 frames, or a pair
        with fewer than 6 correspondences (say which).
    """
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    d = np.asarray(depths, dtype=np.float64)
    if d.ndim != 3 or d.shape[0] < 2:
        raise ValueError(f"depths must have shape (T >= 2, H, W); got {d.shape}")
    if np.any(d[np.isfinite(d)] < 0):
        raise ValueError("depths must not be negative (use NaN or 0 for unknown depth)")
    t_count, h, w = d.shape
    kk = np.asarray(K, dtype=np.float64)
    kk = np.broadcast_to(kk, (t_count, 3, 3)) if kk.shape == (3, 3) else kk
    _check_stack("K", kk, (t_count, 3, 3))
    masks = None
    if static_masks is not None:
        masks = _check_stack("static_masks", static_masks, (t_count, h, w), bool)
    conf = None
    if confidences is not None:
        conf = _check_stack("confidences", confidences, (t_count, h, w))
        if not np.isfinite(conf).all() or np.any(conf < 0):
            raise ValueError("confidences must be finite and >= 0")
    loss = check_choice(loss, ["soft_l1", "linear", "huber", "cauchy"], "loss")
    stride = check_int(stride, "stride", minimum=1)
    max_points_per_pair = check_int(max_points_per_pair, "max_points_per_pair", minimum=6)
    pairs = (
        dict(flows) if isinstance(flows, Mapping) else {(i, i + 1): f for i, f in enumerate(flows)}
    )
    if not isinstance(flows, Mapping) and len(pairs) != t_count - 1:
        raise ValueError(f"give {t_count - 1} consecutive flows; got {len(pairs)}")
    maps = [pointmap_from_depth(d[i], kk[i]) for i in range(t_count)]
    rng = np.random.default_rng(seed)
    data = []
    for (i, j), flow in sorted(pairs.items()):
        if not (0 <= i < t_count and 0 <= j < t_count and i != j):
            raise ValueError(f"flow pair {(i, j)} does not name two frames of {t_count}")
        f = np.asarray(flow, dtype=np.float64)
        if f.shape != (h, w, 2):
            raise ValueError(f"flow {(i, j)} must have shape {(h, w, 2)}; got {f.shape}")
        f = np.nan_to_num(f, nan=1e9)  # unknown flow lands outside the image: dropped
        xi, xj, wt = pointmap_correspondences(
            maps[i], maps[j], f,
            mask_i=None if masks is None else masks[i],
            mask_j=None if masks is None else masks[j],
            conf_i=None if conf is None else conf[i],
            conf_j=None if conf is None else conf[j],
            stride=stride,
        )  # fmt: skip
        if len(xi) < 6:
            raise ValueError(
                f"frames {i} and {j} share only {len(xi)} valid correspondences (need 6)"
            )
        if len(xi) > max_points_per_pair:
            pick = rng.choice(len(xi), max_points_per_pair, replace=False)
            xi, xj, wt = xi[pick], xj[pick], wt[pick]
        data.append((i, j, xi, xj, wt))

    # initial poses: chain the closed-form similarities along the pairs from frame 0
    rot = [None] * t_count
    trans = [None] * t_count
    scl = [None] * t_count
    rot[0], trans[0], scl[0] = np.eye(3), np.zeros(3), 1.0
    for _ in range(t_count):
        for i, j, xi, xj, wt in data:
            for a, b, xa, xb in ((i, j, xi, xj), (j, i, xj, xi)):
                if rot[a] is not None and rot[b] is None:
                    # world(b) = s_a R_a (s R x_b + t) + t_a with x_a ~ s R x_b + t
                    s, r, tt = fit_similarity(xb, xa, wt, scale=scale)
                    rot[b] = rot[a] @ r
                    trans[b] = scl[a] * rot[a] @ tt + trans[a]
                    scl[b] = scl[a] * s
    missing = [k for k in range(t_count) if rot[k] is None]
    if missing:
        raise ValueError(f"frames {missing} are not linked to frame 0 by any flow pair")

    per = 7 if scale else 6

    def unpack(x):
        rs, ts, ss = [np.eye(3)], [np.zeros(3)], [1.0]
        for k in range(t_count - 1):
            p = x[per * k : per * (k + 1)]
            rs.append(so3_exp(p[:3]))
            ts.append(p[3:6])
            ss.append(float(np.exp(p[6])) if scale else 1.0)
        return rs, ts, ss

    x0 = np.concatenate([
        np.r_[so3_log(rot[k]), trans[k], [np.log(scl[k])] if scale else []]
        for k in range(1, t_count)
    ])  # fmt: skip
    sqrt_w = [np.sqrt(wt)[:, None] for *_, wt in data]

    def residuals(x):
        rs, ts, ss = unpack(x)
        out = []
        for (i, j, xi, xj, _), sw in zip(data, sqrt_w, strict=True):
            wi = ss[i] * xi @ rs[i].T + ts[i]
            wj = ss[j] * xj @ rs[j].T + ts[j]
            out.append((sw * (wi - wj)).ravel())
        return np.concatenate(out)

    rows = sum(3 * len(xi) for _, _, xi, _, _ in data)
    sparsity = lil_matrix((rows, per * (t_count - 1)), dtype=np.int8)
    start = 0
    for i, j, xi, _, _ in data:
        n = 3 * len(xi)
        for k in (i, j):
            if k > 0:
                sparsity[start : start + n, per * (k - 1) : per * k] = 1
        start += n
    fit = least_squares(
        residuals, x0, jac_sparsity=sparsity, loss=loss, x_scale="jac", method="trf",
        f_scale=_residual_scale(residuals(x0)), max_nfev=200,
    )  # fmt: skip
    rs, ts, ss = unpack(fit.x)
    c2w = np.tile(np.eye(4), (t_count, 1, 1))
    for k in range(t_count):
        c2w[k, :3, :3], c2w[k, :3, 3] = rs[k], ts[k]
    fused = []
    for i, j, xi, xj, _ in data:
        fused.append(0.5 * (ss[i] * xi @ rs[i].T + ts[i] + ss[j] * xj @ rs[j].T + ts[j]))
    res = residuals(fit.x).reshape(-1, 3)
    total_w = sum(float(wt.sum()) for *_, wt in data)
    rms = float(np.sqrt((res**2).sum() / total_w))
    return PointMapAlignment(c2w, np.asarray(ss), np.concatenate(fused), rms, len(data))


def _residual_scale(res: np.ndarray) -> float:
    """Robust scale of the initial residuals (MAD), the knee of the robust losses."""
    r = np.abs(res[np.isfinite(res)])
    mad = float(np.median(r)) * 1.4826 if r.size else 1.0
    return check_positive(max(mad, 1e-9), "residual scale")
