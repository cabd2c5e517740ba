"""Small dense k-means in numpy (private; the spectral-clustering step of `subspace`).

Lloyd's algorithm [1]_ from greedy k-means++ seeding [2]_ (at each step the candidate
among 2 + log k sampled by squared distance that lowers the potential most, the variant
scikit-learn uses), best of several restarts by inertia. It exists so that the
trajectory-segmentation path does not import scikit-learn (about 1 s of start-up in a
fresh process) for problems of a few hundred points in at most a handful of dimensions.

References
----------
.. [1] S. Lloyd, "Least squares quantization in PCM", IEEE Trans. Information Theory
   28(2), 1982.
.. [2] D. Arthur and S. Vassilvitskii, "k-means++: the advantages of careful seeding",
   SODA 2007.
"""

from __future__ import annotations

import numpy as np

__all__ = ["kmeans_lloyd"]


def _sq_dist(x: np.ndarray, centers: np.ndarray, x_sq: np.ndarray) -> np.ndarray:
    d = x_sq[:, None] - 2.0 * (x @ centers.T) + (centers * centers).sum(axis=1)[None, :]
    return np.maximum(d, 0.0)


def _seed_plus_plus(x: np.ndarray, k: int, x_sq: np.ndarray, gen: np.random.Generator):
    n = x.shape[0]
    trials = 2 + int(np.log(k))
    centers = np.empty((k, x.shape[1]))
    centers[0] = x[gen.integers(n)]
    closest = _sq_dist(x, centers[:1], x_sq)[:, 0]
    for c in range(1, k):
        total = closest.sum()
        if total <= 0:  # fewer distinct points than clusters
            centers[c] = x[gen.integers(n)]
            continue
        cand = np.searchsorted(np.cumsum(closest), gen.random(trials) * total)
        cand = np.minimum(cand, n - 1)
        d = np.minimum(closest[:, None], _sq_dist(x, x[cand], x_sq))
        best = int(np.argmin(d.sum(axis=0)))
        centers[c] = x[cand[best]]
        closest = d[:, best]
    return centers


def kmeans_lloyd(
    x: np.ndarray,
    k: int,
    *,
    gen: np.random.Generator,
    n_init: int = 10,
    max_iter: int = 300,
    tol: float = 1e-4,
) -> tuple[np.ndarray, np.ndarray, float]:
    """k-means of the rows of `x`: best of `n_init` greedy k-means++ + Lloyd runs.

    Parameters
    ----------
    x : ndarray of shape (N, D), float64
        Points (trusted: finite, N >= k).
    k : int
        Number of clusters.
    gen : Generator
        Random source of the seeding.
    n_init : int, default 10
        Number of restarts; the lowest inertia wins.
    max_iter : int, default 300
        Lloyd iterations per restart.
    tol : float, default 1e-4
        Stop when the squared centre shift falls below `tol` times the mean per-feature
        variance of `x` (scale-free, as in scikit-learn).

    Returns
    -------
    labels : ndarray of shape (N,), int64
    centers : ndarray of shape (k, D)
    inertia : float
        Sum of squared distances to the assigned centres.
    """
    x = np.asarray(x, dtype=np.float64)
    x_sq = (x * x).sum(axis=1)
    stop = tol * float(np.mean(np.var(x, axis=0)))
    best: tuple[np.ndarray, np.ndarray, float] | None = None
    eye = np.eye(k)
    for _ in range(max(1, n_init)):
        centers = _seed_plus_plus(x, k, x_sq, gen)
        for _ in range(max_iter):
            labels = np.argmin(_sq_dist(x, centers, x_sq), axis=1)
            onehot = eye[labels]
            counts = onehot.sum(axis=0)
            sums = onehot.T @ x
            new = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], centers)
            shift = float(((new - centers) ** 2).sum())
            centers = new
            if shift <= stop:
                break
        d = _sq_dist(x, centers, x_sq)
        labels = np.argmin(d, axis=1)
        inertia = float(d[np.arange(x.shape[0]), labels].sum())
        if best is None or inertia < best[2]:
            best = (labels.astype(np.int64), centers, inertia)
    assert best is not None
    return best
