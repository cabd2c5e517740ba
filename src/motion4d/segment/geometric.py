"""Two-view geometric affinities of trajectories: ordered residual kernels of motion models.

Xu, Cheong and Li [1]_ segment feature trajectories by the two-view motion models that
explain them (affine, homography, fundamental matrix), not only by the subspace their
stacked coordinates span: between pairs of frames, many model hypotheses are drawn
from small neighbourhoods of points, every trajectory ranks the hypotheses by its
residual, and two trajectories are alike when their best hypotheses coincide (the
ordered residual kernel of Chin, Wang and Suter [2]_). The kernels of the frame pairs
are summed into one affinity, which is combined with a subspace affinity (kernel
addition in [1]_) and split by spectral clustering.

Every choice here is scale-free: the hypotheses are ranked per point (no inlier
threshold in pixels), neighbourhoods are counted in points, and the frame pairs are
spread over the sequence by fractions of its length.

References
----------
.. [1] X. Xu, L.-F. Cheong and Z. Li, "Motion Segmentation by Exploiting Complementary
   Geometric Models", CVPR 2018.
.. [2] T.-J. Chin, H. Wang and D. Suter, "The Ordered Residual Kernel for Robust Motion
   Subspace Clustering", NIPS 2009.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from motion4d.segment.subspace import measurement_matrix
from motion4d.types import Tracks

__all__ = [
    "GEOMETRIC_MODELS",
    "GeometricKernel",
    "geometric_affinity",
    "geometric_kernel",
    "knn_sparsify",
]


class GeometricKernel(NamedTuple):
    """A geometric kernel and how well its two-view model explains the motion.

    Attributes
    ----------
    affinity : ndarray of shape (N, N)
        The averaged ordered residual kernel (see `geometric_affinity`).
    fit : float
        Median over the frame pairs of median_i c_i / median_i |p2_i - p1_i|, where c_i
        is point i's transfer error under the last of the hypotheses it keeps (the
        kernel's cut), relative to the typical displacement (normalised coordinates).
        Near 0 when the model explains the motion; near 1 or above when it does not
        (or nothing moves).
    """

    affinity: np.ndarray
    fit: float


#: Two-view models: name -> number of correspondences of a minimal sample.
GEOMETRIC_MODELS = {"affine": 3, "homography": 4, "fundamental": 8}


def _normalize(p: np.ndarray) -> np.ndarray:
    """Isotropic (Hartley) normalization of (N, 2) points: centroid 0, mean norm sqrt 2."""
    c = p - p.mean(axis=0)
    scale = np.sqrt(2.0) / max(float(np.linalg.norm(c, axis=1).mean()), 1e-12)
    return c * scale


def _fit_homographies(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """DLT homographies of (M, 4, 2) correspondences, batched; (M, 3, 3)."""
    m = src.shape[0]
    x, y = src[..., 0], src[..., 1]
    u, v = dst[..., 0], dst[..., 1]
    one, zero = np.ones_like(x), np.zeros_like(x)
    rows_a = np.stack([-x, -y, -one, zero, zero, zero, u * x, u * y, u], axis=-1)
    rows_b = np.stack([zero, zero, zero, -x, -y, -one, v * x, v * y, v], axis=-1)
    a = np.concatenate([rows_a, rows_b], axis=1)  # (M, 8, 9)
    _, _, vt = np.linalg.svd(a)
    return vt[:, -1].reshape(m, 3, 3)


def _fit_affines(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Exact affine maps of (M, 3, 2) correspondences, batched; (M, 3, 3)."""
    m = src.shape[0]
    a = np.concatenate([src, np.ones((m, 3, 1))], axis=2)  # (M, 3, 3)
    # singular samples (collinear points) get a least-squares fit
    sol = np.linalg.pinv(a) @ dst  # (M, 3, 2)
    out = np.zeros((m, 3, 3))
    out[:, :2, :] = np.transpose(sol, (0, 2, 1))
    out[:, 2, 2] = 1.0
    return out


def _fit_fundamentals(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Eight-point fundamental matrices of (M, 8, 2) correspondences, rank 2; (M, 3, 3).

    The points are already Hartley-normalised per frame (`_normalize`), so the linear
    eight-point solution of x2^T F x1 = 0 is the normalised algorithm of Hartley.
    """
    x1, y1 = src[..., 0], src[..., 1]
    x2, y2 = dst[..., 0], dst[..., 1]
    one = np.ones_like(x1)
    a = np.stack([x2 * x1, x2 * y1, x2, y2 * x1, y2 * y1, y2, x1, y1, one], axis=-1)
    _, _, vt = np.linalg.svd(a)
    f = vt[:, -1].reshape(-1, 3, 3)
    u, sv, vt = np.linalg.svd(f)
    sv[:, 2] = 0.0
    return (u * sv[:, None, :]) @ vt


def _sampson(f: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Sampson distances of every point under every fundamental matrix; (M, N)."""
    h1 = np.column_stack([p1, np.ones(len(p1))])
    h2 = np.column_stack([p2, np.ones(len(p2))])
    fx1 = np.einsum("mij,nj->mni", f, h1)
    ftx2 = np.einsum("mji,nj->mni", f, h2)
    num = np.einsum("mni,ni->mn", fx1, h2)
    den = fx1[..., 0] ** 2 + fx1[..., 1] ** 2 + ftx2[..., 0] ** 2 + ftx2[..., 1] ** 2
    return np.abs(num) / np.sqrt(np.maximum(den, 1e-300))


def _residuals(h: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Transfer errors |p2 - H p1| of every point under every model; (M, N)."""
    q = np.einsum("mij,nj->mni", h[:, :, :2], p1) + h[:, None, :, 2]
    w = q[..., 2]
    w = np.where(np.abs(w) > 1e-12, w, 1e-12)
    d = q[..., :2] / w[..., None] - p2[None]
    return np.sqrt((d * d).sum(axis=2))


def _pair_kernel(
    p1: np.ndarray,
    p2: np.ndarray,
    model: str,
    num_hypotheses: int,
    neighbours: int,
    top: float,
    gen: np.random.Generator,
) -> np.ndarray:
    n = p1.shape[0]
    size = GEOMETRIC_MODELS[model]
    k = int(min(max(neighbours, size), n))
    seeds = gen.integers(n, size=num_hypotheses)
    d = ((p1[seeds, None, :] - p1[None, :, :]) ** 2).sum(axis=2)  # (M, N)
    d[np.arange(num_hypotheses), seeds] = np.inf
    knn = np.argpartition(d, k - 2, axis=1)[:, : k - 1]  # the seed's k - 1 nearest others
    pick = np.argsort(gen.random((num_hypotheses, k - 1)), axis=1)[:, : size - 1]
    idx = np.concatenate([seeds[:, None], np.take_along_axis(knn, pick, axis=1)], axis=1)
    if model == "fundamental":
        r = _sampson(_fit_fundamentals(p1[idx], p2[idx]), p1, p2).T  # (N, M)
    else:
        fit = _fit_homographies if model == "homography" else _fit_affines
        r = _residuals(fit(p1[idx], p2[idx]), p1, p2).T  # (N, M)
    count = int(max(1, round(top * num_hypotheses)))
    best = np.argpartition(r, count - 1, axis=1)[:, :count]
    b = np.zeros((n, num_hypotheses), dtype=np.float32)
    np.put_along_axis(b, best, 1.0, axis=1)
    moved = float(np.median(np.linalg.norm(p2 - p1, axis=1)))
    # the residual at the kernel's cut (the count-th best hypothesis): a point's own
    # sample fits it exactly, so the best one says nothing
    cut = np.take_along_axis(r, best, axis=1).max(axis=1)
    fit = float(np.median(cut)) / moved if moved > 0 else np.inf
    return (b @ b.T).astype(np.float64) / count, fit


def geometric_affinity(tracks: Tracks | np.ndarray, **options: object) -> np.ndarray:
    """Ordered-residual-kernel affinity of trajectories (`geometric_kernel`'s affinity).

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Complete trajectories.
    **options
        Keyword options of `geometric_kernel`.

    Returns
    -------
    ndarray of shape (N, N), float64
    """
    return geometric_kernel(tracks, **options).affinity


def geometric_kernel(
    tracks: Tracks | np.ndarray,
    *,
    model: str = "homography",
    num_pairs: int = 8,
    gap: float = 0.25,
    num_hypotheses: int = 200,
    neighbours: int = 10,
    top: float = 0.1,
    rng: int | np.random.Generator | None = None,
) -> GeometricKernel:
    """Ordered-residual kernel of trajectories under a two-view model [1]_ [2]_.

    For `num_pairs` pairs of frames (t, t + g), g = max(1, round(gap F)), spread evenly
    over the F frames, `num_hypotheses` models are fitted to minimal samples (a random
    point and the others drawn among its `neighbours` nearest points in frame t), every
    trajectory keeps the fraction `top` of the hypotheses with its smallest transfer
    errors, and the kernel of the pair is the overlap of those sets between two
    trajectories, |S_i & S_j| / |S_i| (Chin et al.'s ordered residual kernel). The kernels
    are averaged over the pairs.

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Complete trajectories (F >= 2).
    model : {"homography", "affine", "fundamental"}, default "homography"
        The two-view model (a key of `GEOMETRIC_MODELS`); for "fundamental" the
        residual is the Sampson distance to the epipolar geometry of an eight-point fit.
    num_pairs : int, default 8
        Number of frame pairs (fewer when the sequence is short).
    gap : float, default 0.25
        Frame distance of a pair as a fraction of the sequence length.
    num_hypotheses : int, default 200
        Model hypotheses per frame pair.
    neighbours : int, default 10
        Size of the neighbourhood a minimal sample is drawn from.
    top : float, default 0.1
        Fraction of the hypotheses each trajectory keeps.
    rng : int, Generator or None
        Random source of the sampling.

    Returns
    -------
    GeometricKernel
        The affinity (N, N), symmetric, in [0, 1], zero diagonal, and the model's fit.

    Raises
    ------
    ValueError
        If `model` is unknown, the trajectories are incomplete or a parameter is out of
        range.
    """
    if model not in GEOMETRIC_MODELS:
        raise ValueError(f"model must be one of {list(GEOMETRIC_MODELS)}; got {model!r}")
    if num_pairs < 1 or num_hypotheses < 1 or neighbours < 1 or not 0 < top <= 1:
        raise ValueError(
            "need num_pairs, num_hypotheses, neighbours >= 1 and 0 < top <= 1; got "
            f"{num_pairs}, {num_hypotheses}, {neighbours}, {top}"
        )
    if not 0 < gap <= 1:
        raise ValueError(f"gap must be in (0, 1]; got {gap}")
    w = measurement_matrix(tracks)
    if not np.isfinite(w).all():
        raise ValueError("geometric_affinity needs complete trajectories (no NaN)")
    gen = np.random.default_rng(rng)
    frames = w.shape[0] // 2
    n = w.shape[1]
    if frames < 2:
        raise ValueError(f"geometric_affinity needs at least 2 frames; got {frames}")
    g = int(min(max(1, round(gap * frames)), frames - 1))
    starts = np.unique(np.linspace(0, frames - 1 - g, num=num_pairs).round().astype(int))
    pts = w.reshape(frames, 2, n).transpose(0, 2, 1)  # (F, N, 2)
    total = np.zeros((n, n))
    fits = []
    for t in starts:
        p1, p2 = _normalize(pts[t]), _normalize(pts[t + g])
        kernel, fit = _pair_kernel(p1, p2, model, num_hypotheses, neighbours, top, gen)
        total += kernel
        fits.append(fit)
    total /= len(starts)
    total = 0.5 * (total + total.T)
    np.fill_diagonal(total, 0.0)
    return GeometricKernel(total, float(np.median(fits)))


def knn_sparsify(affinity: np.ndarray, neighbours: int) -> np.ndarray:
    """Keep each row's `neighbours` largest affinities, symmetrized by the maximum.

    Parameters
    ----------
    affinity : ndarray of shape (N, N)
        Non-negative affinities.
    neighbours : int
        Entries kept per row (all when >= N - 1).

    Returns
    -------
    ndarray of shape (N, N), float64
        The k-nearest-neighbour graph of `affinity`, max(A_k, A_k^T).
    """
    a = np.asarray(affinity, dtype=np.float64)
    k = int(min(neighbours, a.shape[0] - 1))
    if k < 1:
        raise ValueError(f"neighbours must be >= 1 (and N >= 2); got {neighbours}")
    idx = np.argpartition(-a, k - 1, axis=1)[:, :k]
    out = np.zeros_like(a)
    np.put_along_axis(out, idx, np.take_along_axis(a, idx, axis=1), axis=1)
    return np.maximum(out, out.T)
