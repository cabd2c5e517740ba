"""Affine and homography motion layers from a dense flow field (Wang & Adelson 1994).

The layer decomposition of Wang and Adelson [1]_: the frame is cut into small
patches, an affine motion is fitted to the flow of each patch by linear least
squares (the closed form of the Rabaud report [2]_, eq. 12: the 3 x 3 normal
equations of ``u = a0 + a1 x + a2 y`` and ``v = a3 + a4 x + a5 y``), the
affine parameters of the reliable patches are clustered by k-means into motion
hypotheses, and then two steps alternate: every pixel goes to the layer whose
motion explains its flow best, and every layer's motion is refitted on its
pixels. Layers whose motions become alike are merged and layers with too
little support are dropped, so the number of layers is found when it is not
given. Homography layers refit each layer with the DLT of
`motion4d.geometry.HomographyModel` instead of the affine least squares.

Motions are stored as 3 x 3 matrices acting on homogeneous pixel coordinates
(x, y, 1), the convention of `motion4d.geometry`; the flow a motion M predicts
at x is ``M(x) - x``.

References
----------
.. [1] J. Y. A. Wang, E. H. Adelson, "Representing moving images with layers",
   IEEE Transactions on Image Processing 3(5), 1994.
.. [2] V. Rabaud, the motion report of the project, eq. 12 (least-squares affine
   motion from optical flow).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from motion4d._validate import check_choice, check_flow, check_positive

__all__ = [
    "LAYER_MODELS",
    "MotionLayers",
    "assign_to_motions",
    "fit_affine_flow",
    "fit_homography_flow",
    "fit_patch_affines",
    "motion_layers",
    "motion_residuals",
    "predicted_flow",
]

LAYER_MODELS = ("affine", "homography")


@dataclass(frozen=True)
class MotionLayers:
    """Result of `motion_layers`; falsy (with `message`) when no layer was found.

    Attributes
    ----------
    labels : ndarray of shape (H, W), int32
        Layer index of each pixel, -1 where no layer explains the flow.
    motions : ndarray of shape (K, 3, 3), float64
        Motion of each layer (frame t to frame t+1 pixel coordinates).
    residuals : ndarray of shape (K, H, W), float32
        Flow residual (pixels) of every pixel under every layer's motion.
    model : str
        "affine" or "homography".
    num_iter : int
        Assignment / refit iterations run.
    message : str
        Empty on success.
    """

    labels: np.ndarray
    motions: np.ndarray
    residuals: np.ndarray
    model: str
    num_iter: int = 0
    message: str = ""

    def __bool__(self) -> bool:
        return len(self.motions) > 0

    @property
    def num_layers(self) -> int:
        """Number of layers K."""
        return len(self.motions)


@dataclass
class _Grid:
    """Pixel coordinates of an (H, W) frame, shared by the solvers."""

    height: int
    width: int
    x: np.ndarray = field(init=False)
    y: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        ys, xs = np.mgrid[0 : self.height, 0 : self.width]
        self.x = xs.astype(np.float64)
        self.y = ys.astype(np.float64)


def predicted_flow(motion: np.ndarray, height: int, width: int) -> np.ndarray:
    """Flow ``M(x) - x`` that a 3 x 3 motion predicts on an (H, W) grid.

    Parameters
    ----------
    motion : ndarray of shape (3, 3) or (K, 3, 3)
    height, width : int

    Returns
    -------
    ndarray of shape (H, W, 2) or (K, H, W, 2), float32
    """
    m = np.asarray(motion, np.float64)
    single = m.ndim == 2
    m = m.reshape(-1, 3, 3)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
    out = np.empty((len(m), height, width, 2), np.float32)
    for k, mk in enumerate(m):
        px = mk[0, 0] * xs + mk[0, 1] * ys + mk[0, 2]
        py = mk[1, 0] * xs + mk[1, 1] * ys + mk[1, 2]
        if not (mk[2, 0] == mk[2, 1] == 0.0 and mk[2, 2] == 1.0):
            # projective: divide by w (an affine motion's w is exactly 1)
            w = mk[2, 0] * xs + mk[2, 1] * ys + mk[2, 2]
            w = np.where(np.abs(w) < 1e-12, 1e-12, w)
            px /= w
            py /= w
        out[k, ..., 0] = px - xs
        out[k, ..., 1] = py - ys
    return out[0] if single else out


def motion_residuals(flow: np.ndarray, motions: np.ndarray) -> np.ndarray:
    """Endpoint distance between `flow` and the flow of each motion, (K, H, W) float32.

    Unknown (NaN) flow gives NaN residuals.
    """
    f = check_flow(flow)
    pred = predicted_flow(np.asarray(motions).reshape(-1, 3, 3), *f.shape[:2])
    d = pred - f[None]
    return np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)


def _affine_from_params(p: np.ndarray) -> np.ndarray:
    """(N, 6) flow-affine parameters (a0..a5 of u, v) to (N, 3, 3) motions."""
    out = np.zeros((len(p), 3, 3))
    out[:, 0] = [1.0, 0.0, 0.0] + p[:, [1, 2, 0]]
    out[:, 1] = [0.0, 1.0, 0.0] + p[:, [4, 5, 3]]
    out[:, 2, 2] = 1.0
    return out


def _solve_normal(ata: np.ndarray, atb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve batched 3 x 3 normal equations; returns solutions and a well-posed mask."""
    det = np.linalg.det(ata)
    scale = np.einsum("...ii->...", ata) ** 3 + 1e-300
    ok = np.abs(det) > 1e-10 * scale
    sol = np.zeros(atb.shape)
    if ok.any():
        sol[ok] = np.linalg.solve(ata[ok], atb[ok])
    return sol, ok


def fit_affine_flow(
    flow: np.ndarray, mask: np.ndarray | None = None, *, weights: np.ndarray | None = None
) -> np.ndarray | None:
    """Least-squares affine motion of the flow on a region ([2]_ eq. 12).

    Solves the normal equations ``(sum w phi phi^T) a = sum w phi u`` (and the
    same for v) with ``phi = (1, x, y)``.

    Parameters
    ----------
    flow : ndarray of shape (H, W, 2)
    mask : ndarray of shape (H, W), bool, optional
        Region; all finite flow by default.
    weights : ndarray of shape (H, W), optional
        Per-pixel weights.

    Returns
    -------
    ndarray of shape (3, 3) or None
        The motion matrix, or None when the region is degenerate (fewer than
        three non-collinear pixels).
    """
    f = check_flow(flow)
    h, w = f.shape[:2]
    sel = _region(f, mask)
    ys, xs = np.nonzero(sel)
    if len(xs) < 3:
        return None
    wt = np.ones(len(xs)) if weights is None else np.asarray(weights, np.float64)[sel]
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    phi = np.stack([np.ones(len(xs)), xs - cx, ys - cy], axis=1)
    ata = (phi * wt[:, None]).T @ phi
    atb = (phi * wt[:, None]).T @ f[sel].astype(np.float64)
    sol, ok = _solve_normal(ata[None], atb[None])
    if not ok[0]:
        return None
    return _affine_centered_to_motion(sol[0].T.reshape(1, 6), cx, cy)[0]


def _region(flow: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """Pixels with finite flow, inside `mask` when given -> (H, W) bool."""
    sel = np.isfinite(flow).all(axis=2)
    if mask is not None:
        sel &= np.asarray(mask, bool)
    return sel


def _affine_centered_to_motion(p: np.ndarray, cx: float, cy: float) -> np.ndarray:
    """Params (N, 6) = (u0, ux, uy, v0, vx, vy) about (cx, cy) to (N, 3, 3) motions."""
    q = p.copy()
    q[:, 0] = p[:, 0] - p[:, 1] * cx - p[:, 2] * cy
    q[:, 3] = p[:, 3] - p[:, 4] * cx - p[:, 5] * cy
    return _affine_from_params(q)


def fit_homography_flow(
    flow: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    max_points: int = 3000,
    rng: int | np.random.Generator | None = 0,
) -> np.ndarray | None:
    """Homography mapping the pixels of a region to their flow targets (normalized DLT).

    Uses `motion4d.geometry.HomographyModel.estimate` on (x, x + flow) of at
    most `max_points` pixels drawn at random from the region.

    Returns
    -------
    ndarray of shape (3, 3) or None
        None when the region is degenerate.
    """
    from motion4d.geometry import HomographyModel

    f = check_flow(flow)
    ys, xs = np.nonzero(_region(f, mask))
    if len(xs) < 8:
        return None
    if len(xs) > max_points:
        pick = np.random.default_rng(rng).choice(len(xs), size=max_points, replace=False)
        ys, xs = ys[pick], xs[pick]
    src = np.stack([xs, ys], axis=1).astype(np.float64)
    dst = src + f[ys, xs].astype(np.float64)
    model = HomographyModel.estimate(src, dst)
    if not model:
        return None
    return np.asarray(model.matrix, np.float64)


def fit_patch_affines(
    flow: np.ndarray, *, patch_size: int = 12
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Affine motion of every square patch of a regular grid, by least squares.

    Parameters
    ----------
    flow : ndarray of shape (H, W, 2)
    patch_size : int, default 12
        Side of the patches in pixels.

    Returns
    -------
    params : ndarray of shape (P, 6), float64
        ``(u0, ux, uy, v0, vx, vy)`` of each patch about the frame centre, with
        the linear terms per half frame size (so all six are in pixels).
    rms : ndarray of shape (P,), float64
        Root-mean-square residual of each patch's fit (inf for degenerate patches).
    patch_index : ndarray of shape (H, W), int64
        Patch of each pixel.
    """
    f = check_flow(flow)
    h, w = f.shape[:2]
    ps = max(2, int(patch_size))
    grid = _Grid(h, w)
    cols = (w + ps - 1) // ps
    index = (np.arange(h)[:, None] // ps) * cols + (np.arange(w)[None, :] // ps)
    num = int(index.max()) + 1
    scale = max(h, w) / 2.0
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    xn, yn = (grid.x - cx) / scale, (grid.y - cy) / scale
    valid = np.isfinite(f).all(axis=2)
    idx = index[valid]
    phi = [np.ones(idx.size), xn[valid], yn[valid]]
    uv = [f[..., 0][valid].astype(np.float64), f[..., 1][valid].astype(np.float64)]
    ata = np.zeros((num, 3, 3))
    atb = np.zeros((num, 3, 2))
    for i in range(3):
        for j in range(i, 3):
            s = np.bincount(idx, phi[i] * phi[j], minlength=num)
            ata[:, i, j] = s
            ata[:, j, i] = s
        for c in range(2):
            atb[:, i, c] = np.bincount(idx, phi[i] * uv[c], minlength=num)
    sol, ok = _solve_normal(ata, atb)
    params = np.concatenate([sol[:, :, 0], sol[:, :, 1]], axis=1)
    pred_u = sol[idx, 0, 0] + sol[idx, 1, 0] * phi[1] + sol[idx, 2, 0] * phi[2]
    pred_v = sol[idx, 0, 1] + sol[idx, 1, 1] * phi[1] + sol[idx, 2, 1] * phi[2]
    err2 = (pred_u - uv[0]) ** 2 + (pred_v - uv[1]) ** 2
    count = np.bincount(idx, minlength=num)
    rms = np.sqrt(np.bincount(idx, err2, minlength=num) / np.maximum(count, 1))
    rms[~ok | (count < 6)] = np.inf
    return params, rms, index


def _params_to_motions(params: np.ndarray, height: int, width: int) -> np.ndarray:
    """Normalised patch parameters (see `fit_patch_affines`) to (N, 3, 3) motions."""
    scale = max(height, width) / 2.0
    p = params.copy()
    p[:, [1, 2, 4, 5]] /= scale
    return _affine_centered_to_motion(p, (width - 1) / 2.0, (height - 1) / 2.0)


def assign_to_motions(
    residuals: np.ndarray, *, threshold: float | None = None, sigma: float = 1.0
) -> np.ndarray:
    """Give every pixel to the motion with the smallest (locally smoothed) residual.

    Parameters
    ----------
    residuals : ndarray of shape (K, H, W)
        Flow residual of each pixel under each motion (NaN = unknown).
    threshold : float, optional
        Pixels whose best residual exceeds it are left unlabelled (-1).
    sigma : float, default 1.0
        Gaussian smoothing of the squared residuals before the arg-min (0 = none),
        the local-window assignment of [1]_.

    Returns
    -------
    ndarray of shape (H, W), int32
    """
    from scipy import ndimage

    r = np.asarray(residuals, np.float64)
    r2 = np.where(np.isfinite(r), r * r, np.nan)
    if sigma > 0:
        known = np.isfinite(r2)
        num = ndimage.gaussian_filter(np.where(known, r2, 0.0), (0, sigma, sigma))
        if len(known) and (known == known[:1]).all():  # same unknowns for every motion
            den = ndimage.gaussian_filter(known[0].astype(np.float64), sigma)[None]
        else:
            den = ndimage.gaussian_filter(known.astype(np.float64), (0, sigma, sigma))
        r2 = np.where(den > 1e-6, num / np.maximum(den, 1e-6), np.nan)
    filled = np.where(np.isfinite(r2), r2, np.inf)
    labels = np.argmin(filled, axis=0).astype(np.int32)
    best = np.take_along_axis(filled, labels[None].astype(np.int64), axis=0)[0]
    labels[~np.isfinite(best)] = -1
    if threshold is not None:
        labels[best > threshold * threshold] = -1
    return labels


def _kmeans_params(params: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    from motion4d.segment.flow_cluster import kmeans

    k = min(k, len(np.unique(params, axis=0)))
    return kmeans(params, k, rng=rng)[0]


def motion_layers(
    flow: np.ndarray,
    *,
    num_layers: int | None = None,
    model: str = "affine",
    init_motions: np.ndarray | None = None,
    max_layers: int = 8,
    patch_size: int = 12,
    patch_threshold: float = 0.25,
    threshold: float = 1.0,
    merge_threshold: float = 0.5,
    min_support: float = 0.01,
    core_radius: int = 2,
    num_iter: int = 10,
    rng: int | np.random.Generator | None = 0,
) -> MotionLayers:
    """Decompose a flow field into motion layers (Wang & Adelson [1]_).

    Parameters
    ----------
    flow : ndarray of shape (H, W, 2)
        Flow from frame t to t+1; NaN marks unknown flow.
    num_layers : int, optional
        Number of layers K (background included). By default it is found by
        starting from `max_layers` hypotheses and merging / dropping layers.
    model : {"affine", "homography"}, default "affine"
        Motion model of a layer.
    init_motions : ndarray of shape (J, 3, 3), optional
        Motions carried over from the previous frame, tried first (the temporal
        continuation of [1]_); they keep their indices when they survive.
    max_layers : int, default 8
        Hypotheses clustered from the patches (at least `num_layers`); they are
        merged down to `num_layers` when it is given.
    patch_size : int, default 12
        Side of the patches of the initial affine fits.
    patch_threshold : float, default 0.25
        Patches whose affine fit has an RMS residual above this many pixels are
        not used as hypotheses (they straddle motion boundaries).
    threshold : float, default 1.0
        Pixels whose flow is further than this (pixels) from every layer's
        motion are left out of the refits and reported as -1.
    merge_threshold : float, default 0.5
        Two layers merge when their motions differ by less than this many
        pixels (RMS flow difference over the union of their supports).
    min_support : float, default 0.01
        Layers holding less than this fraction of the pixels are dropped.
    core_radius : int, default 2
        Support is counted after an erosion by this many pixels, so thin strips
        along motion boundaries (where the flow is smoothed across two motions)
        do not survive as layers of their own.
    num_iter : int, default 10
        Assignment / refit iterations.
    rng : int or numpy.random.Generator, optional
        Seed of the k-means initialisation.

    Returns
    -------
    MotionLayers
        Falsy when no patch gave a reliable affine fit.

    Raises
    ------
    ValueError
        For an invalid flow or parameters (`num_layers` < 1 or larger than the
        number of patches).
    """
    from scipy import ndimage

    f = check_flow(flow)
    h, w = f.shape[:2]
    check_choice(model, LAYER_MODELS, "layer model")
    threshold = check_positive(threshold, "threshold")
    check_positive(patch_size, "patch_size")
    params, rms, _ = fit_patch_affines(f, patch_size=patch_size)
    if num_layers is not None:
        num_layers = int(num_layers)
        if num_layers < 1 or num_layers > len(params):
            raise ValueError(
                f"num_layers must be between 1 and the {len(params)} patches of a {h}x{w} "
                f"frame; got {num_layers}"
            )
    gen = np.random.default_rng(rng)
    good = np.isfinite(rms) & (rms <= patch_threshold)
    if good.sum() < 1 and init_motions is None:
        empty = np.zeros((0, h, w), np.float32)
        return MotionLayers(
            np.full((h, w), -1, np.int32),
            np.zeros((0, 3, 3)),
            empty,
            model,
            message="no patch has a reliable affine motion (untextured or unknown flow)",
        )
    k_init = max_layers if num_layers is None else max(num_layers, max_layers)
    hyps: list[np.ndarray] = []
    if init_motions is not None:
        hyps.extend(np.asarray(init_motions, np.float64).reshape(-1, 3, 3))
    if good.sum() >= 1:
        pool = params[good] if good.sum() >= k_init else params[np.isfinite(rms)]
        centers = _kmeans_params(pool, k_init, gen)
        hyps.extend(_params_to_motions(centers, h, w))
    motions = np.stack(hyps)
    n_pix = h * w
    fit = fit_affine_flow if model == "affine" else fit_homography_flow
    labels = np.full((h, w), -1, np.int32)
    it = 0
    for it in range(1, int(num_iter) + 1):
        res = motion_residuals(f, motions)
        labels = assign_to_motions(res, threshold=threshold)
        new = []
        for k in range(len(motions)):
            sel = labels == k
            core = ndimage.binary_erosion(sel, iterations=core_radius) if core_radius else sel
            if core.sum() < max(8, min_support * n_pix):
                new.append(None)
                continue
            m = fit(f, sel)
            new.append(motions[k] if m is None else m)
        keep = [k for k, m in enumerate(new) if m is not None]
        supports = [labels == k for k in keep]
        motions_list = [new[k] for k in keep]
        min_count = max(8, min_support * n_pix)
        if it < num_iter:
            spawn = _spawn_hypothesis(f, labels, core_radius, min_count, threshold, fit)
            if spawn is not None:
                motions_list.append(spawn[0])
                supports.append(spawn[1])
        if not motions_list:
            break
        motions_new = np.stack(motions_list)
        if num_layers is None or len(motions_new) > num_layers:
            motions_new = _merge(motions_new, f, supports, merge_threshold, num_layers)
        converged = motions_new.shape == motions.shape and np.allclose(
            motions_new, motions, atol=1e-4
        )
        motions = motions_new
        if converged:
            break
    res = motion_residuals(f, motions)
    labels = assign_to_motions(res, threshold=threshold)
    return MotionLayers(labels, motions, res, model, it)


def _spawn_hypothesis(flow, labels, core_radius, min_count, threshold, fit):
    """A new motion for the largest unexplained region, or None.

    The pixels no layer explains (label -1, known flow), opened by `core_radius`,
    are split into connected components; the largest, when it holds at least
    `min_count` pixels and its own fitted motion explains at least half of it,
    becomes a new hypothesis.
    """
    from scipy import ndimage

    unexplained = (labels < 0) & np.isfinite(flow).all(axis=2)
    if core_radius:
        unexplained = ndimage.binary_opening(unexplained, iterations=core_radius)
    comp, count = ndimage.label(unexplained)
    if count == 0:
        return None
    sizes = np.bincount(comp.ravel())[1:]
    best = int(np.argmax(sizes))
    if sizes[best] < min_count:
        return None
    region = comp == best + 1
    m = fit(flow, region)
    if m is None:
        return None
    res = motion_residuals(flow, m[None])[0][region]
    if np.mean(res <= threshold) < 0.5:
        return None
    return m, region


def _merge(
    motions: np.ndarray,
    flow: np.ndarray,
    supports: list[np.ndarray],
    merge_threshold: float,
    num_layers: int | None,
) -> np.ndarray:
    """Greedily merge layers whose predicted flows agree on their supports.

    A pair's distance depends only on the two layers' predicted flows and supports,
    so it is computed once and again only after a merge grows one of the supports.
    """
    h, w = flow.shape[:2]
    pred = predicted_flow(motions, h, w).reshape(len(motions), h * w, 2)
    supports = [np.asarray(s, bool).ravel() for s in supports]
    sizes = [int(s.sum()) for s in supports]
    alive = list(range(len(motions)))
    dists: dict[tuple[int, int], float] = {}
    while len(alive) > 1:
        best, pair = np.inf, None
        for a_i, a in enumerate(alive):
            for b in alive[a_i + 1 :]:
                if (a, b) not in dists:
                    # RMS endpoint difference over the union of the supports
                    region = np.flatnonzero(supports[a] | supports[b])
                    d = pred[a].take(region, axis=0) - pred[b].take(region, axis=0)
                    d *= d
                    dists[a, b] = float(np.sqrt(np.mean(d[:, 0] + d[:, 1]))) if len(region) else 0.0
                dist = dists[a, b]
                if dist < best:
                    best, pair = dist, (a, b)
        must = num_layers is not None and len(alive) > num_layers
        if pair is None or (best >= merge_threshold and not must):
            break
        a, b = pair
        if sizes[b] > sizes[a]:
            a, b = b, a
        supports[a] = supports[a] | supports[b]
        sizes[a] += sizes[b]
        alive.remove(b)
        dists = {key: val for key, val in dists.items() if a not in key}
    alive.sort()
    return motions[alive]
