"""RANSAC over motion subspaces (sequential, as in Tron and Vidal's benchmark [1]_).

The trajectories are projected onto their first 4k principal directions. One
motion at a time, RANSAC [2]_ samples d = 4 trajectories, spans a linear
subspace, counts the trajectories within `threshold` of it and keeps the
subspace with most inliers; its inliers are removed and the search repeats
for the next motion, the last motion taking the remaining points. Every
trajectory is finally assigned to its nearest refitted subspace.

References
----------
.. [1] R. Tron and R. Vidal, "A Benchmark for the Comparison of 3-D Motion
   Segmentation Algorithms", CVPR 2007.
.. [2] M. A. Fischler and R. C. Bolles, "Random Sample Consensus", CACM 24(6), 1981.
"""

from __future__ import annotations

import numpy as np

from motion4d.segment.subspace import SegmentationResult, prepare_complete
from motion4d.types import Tracks

__all__ = ["segment_ransac"]


def _basis(x: np.ndarray, d: int) -> np.ndarray:
    u, _, _ = np.linalg.svd(x, full_matrices=False)
    return u[:, :d]


def _residuals(x: np.ndarray, basis: np.ndarray) -> np.ndarray:
    return np.linalg.norm(x - basis @ (basis.T @ x), axis=0)


def segment_ransac(
    tracks: Tracks | np.ndarray,
    num_motions: int | None = None,
    *,
    subspace_dim: int = 4,
    threshold: float | None = None,
    num_iter: int = 500,
    rng: int | np.random.Generator | None = None,
) -> SegmentationResult:
    """Segment trajectories by sequential RANSAC over d-dimensional subspaces.

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Complete trajectories.
    num_motions : int or None
        Number of motions k; estimated with `estimate_num_motions` when None.
    subspace_dim : int, default 4
        Dimension d of a motion subspace (4 under an affine camera).
    threshold : float or None
        Inlier distance (in the units of the trajectories, as the norm of the
        2F-vector residual). None derives it from the data: 3 sigma sqrt(4k - d),
        with sigma the per-entry noise level estimated from the singular values
        beyond 4k; when the data has no such tail, the median distance of the
        best sampled subspace's points.
    num_iter : int, default 500
        Samples per motion.
    rng : int, Generator or None
        Random source for the samples.

    Returns
    -------
    SegmentationResult
        ``info["threshold"]`` holds the threshold used.

    Raises
    ------
    ValueError
        If trajectories are incomplete or arguments are out of range.
    """
    if subspace_dim < 1 or num_iter < 1:
        raise ValueError(f"subspace_dim and num_iter must be >= 1; got {subspace_dim}, {num_iter}")
    if threshold is not None and not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold must be finite and > 0; got {threshold}")
    w, k, gen = prepare_complete(tracks, num_motions, "ransac", rng)
    n = w.shape[1]
    if k == 1:
        return SegmentationResult(np.zeros(n, dtype=np.int64), 1, "ransac")
    d = int(min(subspace_dim, *w.shape))
    r = int(min(4 * k, *w.shape))
    _, s, vt = np.linalg.svd(w, full_matrices=False)
    x = s[:r, None] * vt[:r]  # (r, N): coordinates in the principal subspace
    thr = threshold
    if thr is None:
        tail = s[r:]
        dof = (w.shape[0] - r) * (n - r)
        if tail.size and dof > 0:
            sigma = float(np.sqrt(np.sum(tail**2) / dof))
            thr = 3.0 * sigma * np.sqrt(max(r - d, 1))
    remaining = np.arange(n)
    bases = []
    for _ in range(k - 1):
        m = remaining.size
        if m <= d:
            break
        best_inl, best_basis, best_count = None, None, -1
        xr = x[:, remaining]
        for _ in range(num_iter):
            sample = gen.choice(m, size=d, replace=False)
            b = _basis(xr[:, sample], d)
            res = _residuals(xr, b)
            t = thr if thr is not None else float(np.median(res))
            inl = res < t
            count = int(inl.sum())
            if count > best_count:
                best_inl, best_basis, best_count = inl, b, count
        assert best_inl is not None and best_basis is not None
        if best_count > d:
            best_basis = _basis(xr[:, best_inl], d)
        bases.append(best_basis)
        remaining = remaining[~best_inl]
    if remaining.size:
        bases.append(_basis(x[:, remaining], min(d, remaining.size)))
    res = np.stack([_residuals(x, b) for b in bases])
    labels = np.argmin(res, axis=0).astype(np.int64)
    # one refit-and-reassign pass (k-subspaces step) with the found groups
    refit = [_basis(x[:, labels == g], d) for g in range(len(bases)) if (labels == g).sum() >= d]
    if len(refit) == len(bases):
        res = np.stack([_residuals(x, b) for b in refit])
        labels = np.argmin(res, axis=0).astype(np.int64)
    _, labels = np.unique(labels, return_inverse=True)
    return SegmentationResult(labels.astype(np.int64), k, "ransac", rank=r, info={"threshold": thr})
