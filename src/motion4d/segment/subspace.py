"""Motion segmentation of feature trajectories by subspace clustering.

Under an affine camera the 2F x N measurement matrix of one rigid motion has
rank at most 4, so trajectories of k independently moving objects lie in a
union of k low-dimensional subspaces of R^2F. This module holds the shared
machinery (input checks, spectral clustering, the normalized-cut value, the
number-of-motions estimates: the relative eigengap of an affinity's normalized
Laplacian and RSIM's joint model selection, low-rank completion of missing
entries) and the shape-interaction methods: the robust shape interaction matrix
(RSIM) of Ji, Salzmann and Li [1]_, the naive shape interaction baseline, and
k-means on the raw trajectories. SSC, LSA and RANSAC live in sibling modules.

References
----------
.. [1] P. Ji, M. Salzmann and H. Li, "Shape Interaction Matrix Revisited and
   Robustified: Efficient Subspace Clustering with Corrupted and Incomplete
   Data", ICCV 2015.
.. [2] J. Costeira and T. Kanade, "A Multibody Factorization Method for
   Independently Moving Objects", IJCV 29(3), 1998.
.. [3] J. Shi and J. Malik, "Normalized Cuts and Image Segmentation", TPAMI
   22(8), 2000.
.. [4] U. von Luxburg, "A Tutorial on Spectral Clustering", Statistics and
   Computing 17(4), 2007.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from motion4d.types import Tracks

__all__ = [
    "SegmentationResult",
    "complete_low_rank",
    "eigengap_num_clusters",
    "estimate_num_motions",
    "measurement_matrix",
    "ncut_value",
    "segment_costeira_kanade",
    "segment_kmeans",
    "segment_rsim",
    "segment_sim",
    "spectral_clustering",
]


@dataclass(frozen=True)
class SegmentationResult:
    """Motion labels of N trajectories.

    A result is falsy (``bool(result) is False``) when the data were degenerate
    and no segmentation could be computed; `message` then says why.

    Parameters
    ----------
    labels : ndarray of shape (N,), int64, or None
        Motion of each trajectory, 0..num_motions-1 (-1 for outliers).
    num_motions : int
        Number of motions used (given or estimated).
    method : str
        Name of the method (a key of `motion4d.segment.METHODS`).
    affinity : ndarray of shape (N, N), float64, or None
        The affinity fed to spectral clustering, when the method builds one.
    rank : int or None
        Rank of the subspace model that was selected, when applicable.
    message : str
        Empty on success; the reason of a failure otherwise.
    info : dict
        Method-specific diagnostics (e.g. the normalized-cut values per rank).
    """

    labels: np.ndarray | None
    num_motions: int
    method: str
    affinity: np.ndarray | None = None
    rank: int | None = None
    message: str = ""
    info: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return self.labels is not None and not self.message


# ---------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------


def measurement_matrix(tracks: Tracks | np.ndarray, name: str = "tracks") -> np.ndarray:
    """Return the 2F x N measurement matrix (float64, NaN where missing).

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Trajectories, or their measurement matrix (rows x1, y1, x2, y2, ...).
    name : str
        Argument name used in error messages.

    Returns
    -------
    ndarray of shape (2F, N), float64
        A new array.

    Raises
    ------
    TypeError
        If `tracks` is neither `Tracks` nor a numeric array.
    ValueError
        If the shape is wrong, there are fewer than 2 trajectories, values are
        infinite, or a whole trajectory is missing.
    """
    if isinstance(tracks, Tracks):
        w = tracks.to_measurement_matrix()
    else:
        arr = np.asarray(tracks)
        if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
            raise TypeError(f"{name} must be Tracks or a numeric (2F, N) array; got {arr.dtype}")
        w = arr.astype(np.float64, copy=True)
    if w.ndim != 2 or w.shape[0] < 2 or w.shape[0] % 2:
        raise ValueError(f"{name} must be a (2F, N) measurement matrix; got shape {w.shape}")
    if w.shape[1] < 2:
        raise ValueError(f"{name} must hold at least 2 trajectories to segment; got {w.shape[1]}")
    if np.isinf(w).any():
        raise ValueError(f"{name} contains infinite coordinates (use NaN for missing entries)")
    observed = np.isfinite(w)
    empty = np.flatnonzero(~observed.any(axis=0))
    if empty.size:
        raise ValueError(f"{name}: trajectory {int(empty[0])} has no visible frame")
    return w


def _check_num_motions(num_motions: object, n: int, name: str = "num_motions") -> int:
    if isinstance(num_motions, bool) or not isinstance(num_motions, (int, np.integer)):
        raise TypeError(f"{name} must be an int; got {num_motions!r}")
    k = int(num_motions)
    if k < 1:
        raise ValueError(f"{name} must be >= 1; got {k}")
    if k > n:
        raise ValueError(f"{name} ({k}) must not exceed the number of trajectories ({n})")
    return k


def require_complete(w: np.ndarray, method: str) -> None:
    """Raise ValueError when `w` has missing entries (`method` cannot fill them)."""
    missing = int((~np.isfinite(w)).sum())
    if missing:
        raise ValueError(
            f"method {method!r} needs complete trajectories; the input has {missing} missing "
            "entries (use method 'ssc' or 'rsim', which handle missing data)"
        )


# ---------------------------------------------------------------------------
# spectral clustering and the normalized cut
# ---------------------------------------------------------------------------


def _normalized_affinity(affinity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = 0.5 * (affinity + affinity.T)
    deg = a.sum(axis=1)
    deg = np.where(deg > 1e-300, deg, 1e-300)
    d = 1.0 / np.sqrt(deg)
    return a * d[:, None] * d[None, :], deg


def _top_eigen(m: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Largest `count` eigenpairs of a symmetric matrix, in decreasing order.

    numpy's full `eigh` (about 20 ms more than scipy's subset driver at N = 459, where
    importing scipy.linalg costs about 0.3 s of a `segment-tracks` call).
    """
    count = min(count, m.shape[0])
    vals, vecs = np.linalg.eigh(m)
    return vals[::-1][:count], vecs[:, ::-1][:, :count]


def spectral_clustering(
    affinity: np.ndarray,
    num_clusters: int,
    *,
    rng: int | np.random.Generator | None = None,
    n_init: int = 10,
) -> tuple[np.ndarray, np.ndarray]:
    """Normalized spectral clustering of an affinity matrix (Shi and Malik [3]_).

    The top k eigenvectors v of D^-1/2 A D^-1/2 (scipy's symmetric
    eigensolver) give the normalized-cut embedding u = D^-1/2 v (the
    generalized eigenvectors of (D - A) u = mu D u, as in scikit-learn's
    `spectral_clustering`), whose rows are grouped by k-means (Lloyd's algorithm
    from greedy k-means++ seeding, best of `n_init`; numpy, no scikit-learn import).

    Parameters
    ----------
    affinity : ndarray of shape (N, N)
        Non-negative, (near) symmetric affinities; it is symmetrized.
    num_clusters : int
        Number of clusters k.
    rng : int, Generator or None
        Seeds k-means.
    n_init : int, default 10
        Number of k-means restarts.

    Returns
    -------
    labels : ndarray of shape (N,), int64
    eigenvalues : ndarray of shape (min(k + 1, N),)
        The largest eigenvalues of D^-1/2 A D^-1/2 (equivalently of D^-1 A),
        in decreasing order.

    Raises
    ------
    ValueError
        If `affinity` is not square, finite and non-negative, or `num_clusters`
        is out of range.
    """
    a = np.asarray(affinity, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"affinity must be a square matrix; got shape {a.shape}")
    if not np.isfinite(a).all() or (a < 0).any():
        raise ValueError("affinity must be finite and non-negative")
    k = _check_num_motions(num_clusters, a.shape[0], "num_clusters")
    return spectral_labels(a, k, np.random.default_rng(rng), n_init)


def spectral_labels(
    a: np.ndarray, k: int, gen: np.random.Generator, n_init: int = 10
) -> tuple[np.ndarray, np.ndarray]:
    """Spectral clustering of affinity `a` into `k` groups: labels and the embedding."""
    from threadpoolctl import threadpool_limits

    from motion4d.segment._kmeans import kmeans_lloyd

    # the problems are small: threads only add overhead (and contention)
    with threadpool_limits(limits=1):
        m, deg = _normalized_affinity(a)
        vals, vecs = _top_eigen(m, k + 1)
        if k == 1:
            return np.zeros(a.shape[0], dtype=np.int64), vals
        # generalized eigenvectors of (D - A) u = mu D u (Shi and Malik's embedding,
        # also scikit-learn's): u = D^-1/2 v
        emb = vecs[:, :k] / np.sqrt(deg)[:, None]
        seed = int(gen.integers(0, 2**31 - 1))
        labels, _, _ = kmeans_lloyd(emb, k, gen=np.random.default_rng(seed), n_init=n_init)
    return labels, vals


def ncut_value(affinity: np.ndarray, labels: np.ndarray) -> float:
    """Normalized-cut value sum_c cut(A_c, V - A_c) / assoc(A_c, V) (Shi and Malik).

    Parameters
    ----------
    affinity : ndarray of shape (N, N)
        Non-negative affinities.
    labels : ndarray of shape (N,), int
        A partition of the N points.

    Returns
    -------
    float
        Between 0 (disconnected clusters) and the number of clusters.
    """
    a = np.asarray(affinity, dtype=np.float64)
    lab = np.asarray(labels)
    a = 0.5 * (a + a.T)
    deg = a.sum(axis=1)
    total = 0.0
    for c in np.unique(lab):
        idx = lab == c
        vol = deg[idx].sum()
        if vol <= 0:
            continue
        within = a[np.ix_(idx, idx)].sum()
        total += 1.0 - within / vol
    return float(total)


# ---------------------------------------------------------------------------
# missing data
# ---------------------------------------------------------------------------


def complete_low_rank(
    w: np.ndarray, rank: int, *, num_iter: int = 100, tol: float = 1e-7, ridge: float = 1e-9
) -> np.ndarray:
    """Fill the missing (NaN) entries of a matrix with a rank-`rank` fit.

    Alternating least squares on W ~ U V^T over the observed entries only (the
    batch counterpart of the GROUSE subspace tracking used by RSIM for
    incomplete data [1]_), started from the SVD of the mean-filled matrix.

    Parameters
    ----------
    w : ndarray of shape (M, N)
        Matrix with NaN where missing.
    rank : int
        Rank of the fit.
    num_iter : int, default 100
        Maximum number of alternations.
    tol : float, default 1e-7
        Stop when the relative change of the fit falls below `tol`.
    ridge : float, default 1e-9
        Tikhonov weight (relative to the data's energy) that keeps rows and
        columns with few observations well posed.

    Returns
    -------
    ndarray of shape (M, N)
        `w` with observed entries kept and missing ones replaced by the fit.
    """
    w = np.asarray(w, dtype=np.float64)
    obs = np.isfinite(w)
    if obs.all():
        return w.copy()
    r = int(max(1, min(rank, *w.shape)))
    filled = np.where(obs, w, 0.0)
    row_mean = filled.sum(axis=1) / np.maximum(obs.sum(axis=1), 1)
    filled = np.where(obs, w, row_mean[:, None])
    u, s, _ = np.linalg.svd(filled, full_matrices=False)
    left = u[:, :r] * s[:r]
    lam = ridge * float(np.mean(filled**2)) * w.shape[0] + 1e-300
    eye = np.eye(r)
    prev = None
    for _ in range(num_iter):
        right = np.empty((w.shape[1], r))
        for j in range(w.shape[1]):
            o = obs[:, j]
            lo = left[o]
            right[j] = np.linalg.solve(lo.T @ lo + lam * eye, lo.T @ w[o, j])
        for i in range(w.shape[0]):
            o = obs[i]
            ro = right[o]
            left[i] = np.linalg.solve(ro.T @ ro + lam * eye, ro.T @ w[i, o])
        fit = left @ right.T
        if prev is not None:
            change = np.linalg.norm(fit - prev) / max(np.linalg.norm(prev), 1e-300)
            if change < tol:
                break
        prev = fit
    return np.where(obs, w, left @ right.T)


def prepare_tracks(
    tracks: Tracks | np.ndarray, num_motions: int | None
) -> tuple[np.ndarray, int | None]:
    """Measurement matrix of `tracks` and the validated number of motions (None stays None)."""
    w = measurement_matrix(tracks)
    k = None if num_motions is None else _check_num_motions(num_motions, w.shape[1])
    return w, k


def prepare_complete(
    tracks: Tracks | np.ndarray,
    num_motions: int | None,
    method: str,
    rng: int | np.random.Generator | None,
) -> tuple[np.ndarray, int, np.random.Generator]:
    """Complete measurement matrix, number of motions (estimated when None) and generator."""
    w, k = prepare_tracks(tracks, num_motions)
    require_complete(w, method)
    gen = np.random.default_rng(rng)
    if k is None:
        k = estimate_num_motions(w, rng=gen)
    return w, k, gen


# ---------------------------------------------------------------------------
# RSIM
# ---------------------------------------------------------------------------


def _rsim_affinity(v: np.ndarray, rank: int, power: float) -> np.ndarray:
    vr = v[:, :rank]
    norms = np.linalg.norm(vr, axis=1, keepdims=True)
    vr = vr / np.where(norms > 1e-300, norms, 1.0)
    z = vr @ vr.T
    np.clip(z, 0.0, 1.0, out=z)
    a = z**power
    np.fill_diagonal(a, 0.0)  # self-affinity says nothing about grouping
    return a


def _rsim_fixed_k(
    v: np.ndarray, k: int, ranks: list[int], power: float, gen: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, int, float, dict]:
    best = None
    bounds: dict[int, float] = {}
    for r in ranks:
        a = _rsim_affinity(v, r, power)
        labels, vals = spectral_labels(a, k, gen)
        gap = float(vals[k - 1] - vals[k]) if vals.size > k else 1.0
        value = ncut_value(a, labels) / max(gap, 1e-12)
        bounds[r] = value
        if best is None or value < best[3]:
            best = (labels, a, r, value)
    assert best is not None
    return best[0], best[1], best[2], best[3], bounds


def _right_singular_vectors(w: np.ndarray, max_rank: int) -> np.ndarray:
    if not np.isfinite(w).all():
        w = complete_low_rank(w, max_rank)
    _, _, vt = np.linalg.svd(w, full_matrices=False)
    return vt.T


def segment_rsim(
    tracks: Tracks | np.ndarray,
    num_motions: int | None = None,
    *,
    power: float = 3.5,
    min_rank_factor: int = 1,
    max_rank_factor: int = 4,
    max_motions: int = 4,
    rng: int | np.random.Generator | None = None,
) -> SegmentationResult:
    """Segment trajectories with the robust shape interaction matrix (RSIM) [1]_.

    For every candidate rank r in [min_rank_factor k, max_rank_factor k] the
    first r right singular vectors V_r of W are taken, their rows normalized
    to unit length, the robust shape interaction matrix Z = V_r V_r^T formed
    and powered element-wise into the affinity A = max(Z, 0)^power, which is
    split by normalized spectral clustering. The rank whose partition has the
    smallest normalized-cut value divided by the eigengap lambda_k -
    lambda_(k+1) of D^-1 A (a perturbation bound on the cut) is kept.

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Trajectories; missing entries (NaN) are filled by a rank-(max_rank_factor k)
        least-squares completion first.
    num_motions : int or None
        Number of motions k; estimated with `estimate_num_motions` when None.
    power : float, default 3.5
        Exponent of the element-wise powering (2 alpha in [1]_; the authors'
        default for motion segmentation).
    min_rank_factor, max_rank_factor : int, default 1 and 4
        The rank search range [min_rank_factor k, max_rank_factor k] (an
        affine motion subspace has dimension <= 4).
    max_motions : int, default 4
        Largest k considered when estimating it (jointly with the rank, see
        `estimate_num_motions`).
    rng : int, Generator or None
        Seeds the k-means step of spectral clustering.

    Returns
    -------
    SegmentationResult
        With the selected `rank` and ``info["bounds"]`` (rank -> normalized-cut bound).

    Raises
    ------
    ValueError, TypeError
        On invalid input (see `measurement_matrix`).
    """
    w, k = prepare_tracks(tracks, num_motions)
    gen = np.random.default_rng(rng)
    check = float(power)
    if not np.isfinite(check) or check <= 0:
        raise ValueError(f"power must be finite and > 0; got {power!r}")
    if min_rank_factor < 1 or max_rank_factor < min_rank_factor:
        raise ValueError(
            "need 1 <= min_rank_factor <= max_rank_factor; "
            f"got {min_rank_factor}, {max_rank_factor}"
        )
    n = w.shape[1]
    estimated = k is None
    if k is None:
        kmax = int(min(max_motions, n // 2))
        ks = list(range(2, kmax + 1)) if kmax >= 2 else [1]
    else:
        ks = [k]
    top = min(max_rank_factor * max(ks), w.shape[0], n)
    if ks == [1]:
        return SegmentationResult(np.zeros(n, dtype=np.int64), 1, "rsim", rank=top)
    v = _right_singular_vectors(w, top)
    k, labels, a, r, bounds = _rsim_search(v, ks, top, check, gen, min_rank_factor, max_rank_factor)
    return SegmentationResult(
        labels, k, "rsim", affinity=a, rank=r, info={"bounds": bounds, "estimated_k": estimated}
    )


# ---------------------------------------------------------------------------
# number of motions
# ---------------------------------------------------------------------------


def _rsim_search(
    v: np.ndarray,
    ks: list[int],
    top: int,
    power: float,
    gen: np.random.Generator,
    min_rank_factor: int = 1,
    max_rank_factor: int = 4,
) -> tuple[int, np.ndarray, np.ndarray, int, dict]:
    best = None
    # When comparing different k, a rank r = k is left out: Z = V_k V_k^T then
    # has rank k, so lambda_(k+1) is suppressed whatever the data and the
    # eigengap (the bound's denominator) is uninformative.
    offset = 1 if len(ks) > 1 else 0
    for k in ks:
        first = max(min_rank_factor * k, k + offset)
        ranks = [r for r in range(first, max_rank_factor * k + 1) if r <= top]
        if not ranks:
            ranks = [top]
        labels, a, r, value, bounds = _rsim_fixed_k(v, k, ranks, power, gen)
        if best is None or value < best[0]:
            best = (value, k, labels, a, r, bounds)
    assert best is not None
    return best[1], best[2], best[3], best[4], best[5]


def eigengap_num_clusters(
    affinity: np.ndarray, *, max_clusters: int = 4, min_gap: float | None = 3.0
) -> int:
    """Number of clusters by the relative eigengaps of the normalized Laplacian.

    With mu_1 = 0 <= mu_2 <= ... the eigenvalues of the normalized Laplacian
    I - D^-1/2 A D^-1/2, a graph made of k weakly coupled clusters has k small
    eigenvalues and a large mu_(k+1) (von Luxburg [4]_, the eigengap heuristic).
    The gap is measured on a log scale, g_k = mu_(k+1) / mu_k for
    2 <= k <= max_clusters, which makes it independent of the affinity's scale
    and of how weak the coupling is overall. When two groups are far apart and a
    third is close to one of them, g_2 is the largest gap although g_3 is large
    too; so the estimate is the largest k whose gap reaches `min_gap`, and the
    k of the largest gap when none does. Decided from the affinity alone (its
    eigenvalues; no clustering is run).

    Parameters
    ----------
    affinity : ndarray of shape (N, N)
        Non-negative, (near) symmetric affinities.
    max_clusters : int, default 4
        Largest number of clusters considered.
    min_gap : float or None, default 3.0
        A gap this large counts as a cluster boundary even when it is not the
        largest; None takes the largest gap only. 3.0 was chosen by
        leave-one-sequence-out on the Hopkins 155 development subset (chosen in 23
        of 24 folds; benchmarks/hopkins155_k.py and benchmarks/RESULTS.md).

    Returns
    -------
    int
        The estimated number of clusters, in [2, max_clusters] (1 when N < 4).

    Raises
    ------
    ValueError
        If `affinity` is not a square, finite, non-negative matrix.
    TypeError
        If `max_clusters` is not an int.
    """
    a = np.asarray(affinity, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"affinity must be a square matrix; got shape {a.shape}")
    if not np.isfinite(a).all() or (a < 0).any():
        raise ValueError("affinity must be finite and non-negative")
    if isinstance(max_clusters, bool) or not isinstance(max_clusters, (int, np.integer)):
        raise TypeError(f"max_clusters must be an int; got {max_clusters!r}")
    if min_gap is not None and not min_gap > 1.0:
        raise ValueError(f"min_gap must be > 1 or None; got {min_gap!r}")
    kmax = int(min(max_clusters, a.shape[0] // 2))
    if kmax < 2:
        return 1
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):  # small problems: threads only add contention
        m, _ = _normalized_affinity(a)
        vals, _ = _top_eigen(m, kmax + 1)
    mu = np.maximum(1.0 - vals, 0.0)  # Laplacian eigenvalues, increasing
    ratios = [mu[k] / max(mu[k - 1], 1e-12) for k in range(2, kmax + 1)]
    if min_gap is not None:
        big = [k for k, g in zip(range(2, kmax + 1), ratios, strict=True) if g >= min_gap]
        if big:
            return max(big)
    return 2 + int(np.argmax(ratios))


def estimate_num_motions(
    tracks: Tracks | np.ndarray,
    *,
    method: str = "ssc",
    max_motions: int = 4,
    power: float = 3.5,
    rng: int | np.random.Generator | None = None,
) -> int:
    """Estimate the number of motions k from the trajectories alone.

    ``"ssc"`` (the default): the relative eigengap (`eigengap_num_clusters`) of
    the Sparse Subspace Clustering affinity (Elhamifar and Vidal; see
    `motion4d.segment.ssc_affinity`), whose graph is close to k disconnected
    components when the k motion subspaces are well separated. Missing entries
    are first filled by a rank-(4 max_motions) completion.

    ``"rsim"``: RSIM [1]_ model selection. RSIM selects the rank r by the
    normalized-cut value of the spectral partition divided by the eigengap
    lambda_k - lambda_(k+1) of D^-1 A, a perturbation bound that is small when the
    affinity is close to k disconnected blocks (von Luxburg [4]_); here the same
    bound is minimized jointly over k in [2, max_motions] and r in [k + 1, 4k]
    (r = k is left out: Z then has rank k, which suppresses lambda_(k+1) whatever
    the data). On the Hopkins 155 development subset it under-estimates k on
    three-motion sequences more often than ``"ssc"`` (the normalized cut, a sum of
    k terms, grows with k).

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Trajectories (NaN where missing).
    method : {"ssc", "rsim"}, default "ssc"
        The model-selection rule.
    max_motions : int, default 4
        Largest number of motions considered.
    power : float, default 3.5
        RSIM powering exponent.
    rng : int, Generator or None
        Seeds spectral clustering's k-means (``"rsim"`` only).

    Returns
    -------
    int
        The estimated k in [1, max_motions] (1 only with fewer than 2 points per motion).

    Raises
    ------
    ValueError
        If `method` is unknown.
    """
    w = measurement_matrix(tracks)
    if isinstance(max_motions, bool) or not isinstance(max_motions, (int, np.integer)):
        raise TypeError(f"max_motions must be an int; got {max_motions!r}")
    if method not in ("ssc", "rsim"):
        raise ValueError(f"method must be 'ssc' or 'rsim'; got {method!r}")
    n = w.shape[1]
    kmax = int(min(max_motions, n // 2))
    if kmax < 2:
        return 1
    if method == "ssc":
        from motion4d.segment.ssc import ssc_affinity

        if not np.isfinite(w).all():
            w = complete_low_rank(w, int(min(4 * kmax, *w.shape)))
        return eigengap_num_clusters(ssc_affinity(w), max_clusters=kmax)
    top = min(4 * kmax, w.shape[0], n)
    v = _right_singular_vectors(w, top)
    k, *_ = _rsim_search(v, list(range(2, kmax + 1)), top, float(power), np.random.default_rng(rng))
    return k


# ---------------------------------------------------------------------------
# baselines
# ---------------------------------------------------------------------------


def segment_sim(
    tracks: Tracks | np.ndarray,
    num_motions: int | None = None,
    *,
    power: float = 4.0,
    rng: int | np.random.Generator | None = None,
) -> SegmentationResult:
    """Naive shape-interaction baseline: rank 4k, normalized rows, |V V^T|^power.

    The shape interaction matrix Q = V V^T of Costeira and Kanade [2]_ with the
    rank fixed to 4k, rows of V normalized and the affinity |Q|^power split by
    spectral clustering. RSIM [1]_ differs by selecting the rank.

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Complete trajectories.
    num_motions : int or None
        Number of motions; estimated when None.
    power : float, default 4.0
        Element-wise exponent of the affinity.
    rng : int, Generator or None
        Seeds k-means.

    Returns
    -------
    SegmentationResult

    Raises
    ------
    ValueError
        If trajectories are incomplete.
    """
    w, k, gen = prepare_complete(tracks, num_motions, "sim", rng)
    n = w.shape[1]
    if k == 1:
        return SegmentationResult(np.zeros(n, dtype=np.int64), 1, "sim")
    r = min(4 * k, w.shape[0], n)
    _, _, vt = np.linalg.svd(w, full_matrices=False)
    v = vt[:r].T
    norms = np.linalg.norm(v, axis=1, keepdims=True)
    v = v / np.where(norms > 1e-300, norms, 1.0)
    a = np.abs(v @ v.T) ** float(power)
    np.fill_diagonal(a, 0.0)
    labels, _ = spectral_labels(a, k, gen)
    return SegmentationResult(labels, k, "sim", affinity=a, rank=r)


def segment_kmeans(
    tracks: Tracks | np.ndarray,
    num_motions: int | None = None,
    *,
    rng: int | np.random.Generator | None = None,
) -> SegmentationResult:
    """Naive baseline: k-means (scikit-learn) on the raw 2F-dimensional trajectories.

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Complete trajectories.
    num_motions : int or None
        Number of motions; estimated with `estimate_num_motions` when None.
    rng : int, Generator or None
        Seeds k-means.

    Returns
    -------
    SegmentationResult

    Raises
    ------
    ValueError
        If trajectories are incomplete.
    """
    from sklearn.cluster import KMeans

    w, k, gen = prepare_complete(tracks, num_motions, "kmeans", rng)
    seed = int(gen.integers(0, 2**31 - 1))
    km = KMeans(n_clusters=k, n_init=10, random_state=seed).fit(w.T)
    return SegmentationResult(km.labels_.astype(np.int64), k, "kmeans")


def segment_costeira_kanade(
    tracks: Tracks | np.ndarray,
    num_motions: int | None = None,
    *,
    rank: int | None = None,
    rng: int | np.random.Generator | None = None,
) -> SegmentationResult:
    """Costeira-Kanade multi-body factorization [2]_ (greedy block-diagonal sort of Q).

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Complete trajectories.
    num_motions : int or None
        Number of motions; estimated with `estimate_num_motions` when None.
    rank : int or None
        SVD rank; 4k when None.
    rng : int, Generator or None
        Only used when estimating the number of motions.

    Returns
    -------
    SegmentationResult
        With ``affinity`` the squared shape interaction matrix Q^2.

    Raises
    ------
    ValueError
        If trajectories are incomplete.
    """
    from motion4d.geometry.factorization import costeira_kanade

    w, k, _ = prepare_complete(tracks, num_motions, "costeira-kanade", rng)
    labels, q = costeira_kanade(w, k, rank=rank)
    r = int(min(4 * k if rank is None else rank, *w.shape))
    return SegmentationResult(labels, k, "costeira-kanade", affinity=q**2, rank=r)
