"""Sparse Subspace Clustering (SSC) solved by ADMM (Elhamifar and Vidal [1]_).

Every trajectory is written as a sparse affine combination of the others,

    min ||C||_1 + lambda_z / 2 ||Y - Y C||_F^2  s.t.  1^T C = 1^T, diag(C) = 0

(optionally with sparse outlying entries E, Y = Y C + E), solved with the
authors' alternating direction method of multipliers (appendix of [1]_), made
O(F N^2) per iteration by the Woodbury identity (see `ssc_coefficients`). The
coefficients are thresholded, turned into the symmetric affinity |C| + |C|^T and
split by spectral clustering; when the number of motions is not given it is
read from the affinity's spectrum (`eigengap_num_clusters`).

SSC is the default trajectory segmentation method (first in
`motion4d.segment.METHODS`). By default its affinity is combined with a two-view
geometric kernel (the affine ordered residual kernel of `motion4d.segment.geometric`,
kernel addition as in Xu, Cheong and Li [2]_): on the Hopkins 155 development subset
(24 sequences) that lowers the leave-one-sequence-out misclassification with the number
of motions given from 0.89 % (SSC alone) to 0.64 % (1.48 % -> 1.23 % on three motions;
benchmarks/hopkins155_loo.py). It accepts incomplete trajectories (after a low-rank
completion) like RSIM.

References
----------
.. [1] E. Elhamifar and R. Vidal, "Sparse Subspace Clustering: Algorithm,
   Theory, and Applications", TPAMI 35(11), 2013.
.. [2] X. Xu, L.-F. Cheong and Z. Li, "Motion Segmentation by Exploiting Complementary
   Geometric Models", CVPR 2018.
"""

from __future__ import annotations

import numpy as np

from motion4d.segment.subspace import (
    SegmentationResult,
    complete_low_rank,
    eigengap_num_clusters,
    prepare_tracks,
    spectral_labels,
)
from motion4d.types import Tracks

__all__ = ["segment_ssc", "ssc_affinity", "ssc_coefficients"]

#: Default geometric kernel of `segment_ssc` (model, weight, neighbours), chosen by
#: leave-one-sequence-out on the Hopkins 155 development subset.
GEOMETRIC_MODEL: str | None = "affine"
GEOMETRIC_WEIGHT = 4.0
GEOMETRIC_NEIGHBOURS = 10


def _woodbury_factor(g: np.ndarray) -> np.ndarray:
    """H with (I + G G^T)^-1 X = X - H (G^T X), from a solve of the small system.

    G is L x m with m << L (m = 2F + 1 here): the L x L system of the ADMM is
    never formed, only the m x m matrix I + G^T G (symmetric, eigenvalues >= 1) is
    solved (Woodbury identity; numpy, so that `segment-tracks` does not import
    scipy.linalg).
    """
    small = np.eye(g.shape[1]) + g.T @ g
    return np.linalg.solve(small, g.T).T


#: Below this many coefficient entries ((N + D) x N), the ADMM's element-wise step runs
#: in numpy: loading numba and its cached kernel costs 0.5-1 s in a fresh process, while
#: the numpy step with reused scratch buffers is within about 20 % of the kernel per
#: iteration (2.1 vs 1.8 ms at N = 459), so every Hopkins 155 sequence (N <= 556) stays
#: in numpy (benchmarks/startup.py).
NUMBA_MIN_ENTRIES = 1000 * 1000


def _admm_step_numpy(p0, w, r, q, u3, u, thresh, n_self, n_affine, buffers=None):
    """The fused step of `motion4d.segment._ssc_kernel.admm_step` in numpy (same contract).

    `buffers` are two scratch arrays of the shape of `w` (allocated when None); reusing
    them across iterations avoids fresh page-faulted allocations of the large temporaries.
    """
    c, tmp = buffers if buffers is not None else (np.empty_like(w), np.empty_like(w))
    np.subtract(p0, r, out=r)  # r <- Z, built in place
    r += w
    np.multiply(q[:, None], u3[None, :], out=tmp)
    r -= tmp
    diag = np.arange(n_self)
    r[diag, diag] = 0.0
    np.add(r, u, out=c)  # soft threshold of t = Z + U: t - clip(t)
    np.clip(c, -thresh, thresh, out=tmp)
    c -= tmp
    c[diag, diag] = 0.0
    np.subtract(r, c, out=tmp)  # d = Z - C
    u += tmp
    np.subtract(c, u, out=w)
    err = float(np.abs(tmp, out=tmp).max()) if tmp.size else 0.0
    colsum = r[:n_affine].sum(axis=0) if n_affine else np.zeros(r.shape[1])
    return err, colsum


def ssc_coefficients(
    y: np.ndarray,
    *,
    alpha: float = 800.0,
    affine: bool = True,
    outliers: bool = False,
    num_iter: int = 200,
    tol: float = 2e-4,
) -> np.ndarray:
    """Sparse self-representation coefficients C of the columns of Y by ADMM [1]_.

    Solves the Lasso form of SSC (eq. 14 of [1]_ with lambda_e = 0)

        min ||C||_1 + lambda_z / 2 ||Y - Y C||_F^2  s.t.  1^T C = 1^T, diag(C) = 0

    or, with `outliers`, the form with sparse outlying entries (eq. 15 of [1]_),
    where Y = P Z exactly for the augmented dictionary P = [Y, I / gamma] and
    Z = [C; gamma E], gamma = alpha / ||Y||_1. The ADMM is the authors' (appendix of
    [1]_): the split Z = C with multipliers for it, for the affine constraint and
    (outliers) for Y = P Z; lambda_z = mu1 = alpha / mu_z with
    mu_z = min_j max_(i != j) |y_i^T y_j|, and the penalty mu2 = alpha.

    Each iteration solves (mu1 P^T P + mu2 I + mu2 d d^T) Z = R for an N x N right-hand
    side. With 2F << N that system is a low-rank update of mu2 I: it is applied by the
    Woodbury identity through a Cholesky factor of a (2F + 1) x (2F + 1) matrix, and the
    part of Z that does not change between iterations is computed once, so
    an iteration costs two (2F + 1) x N x N matrix products (O(F N^2), not O(N^3)) plus
    one fused element-wise pass (a numba kernel; numpy below `NUMBA_MIN_ENTRIES`
    coefficients, where loading numba would cost more than it saves); BLAS runs
    single-threaded (the problems are small).

    Parameters
    ----------
    y : ndarray of shape (D, N)
        Data points as columns (complete).
    alpha : float, default 800.0
        Sets lambda_z = alpha / mu_z and the ADMM penalty mu2 = alpha; 800 is the
        authors' setting for motion segmentation.
    affine : bool, default True
        Impose 1^T C = 1^T (affine subspaces).
    outliers : bool, default False
        Model sparse outlying entries E (the augmented dictionary form).
    num_iter : int, default 200
        Maximum number of ADMM iterations (the authors' default).
    tol : float, default 2e-4
        Stop when the primal residuals ||Z - C||_inf, ||1^T Z - 1^T||_inf (affine) and
        ||Y - P Z||_inf (outliers) fall below it (the authors' default).

    Returns
    -------
    ndarray of shape (N, N), float64
        The coefficient matrix, zero diagonal.

    Raises
    ------
    ValueError
        If `y` is not a finite 2-D array with at least 2 columns, or `alpha`,
        `num_iter` or `tol` is not positive.

    Notes
    -----
    Memory is four (N + D) x N float64 arrays (about 10 MB for N = 550).
    """
    from threadpoolctl import threadpool_limits

    y = np.ascontiguousarray(y, dtype=np.float64)
    if y.ndim != 2 or y.shape[1] < 2 or not np.isfinite(y).all():
        raise ValueError(f"y must be a finite (D, N) array with N >= 2; got shape {y.shape}")
    if not alpha > 0:
        raise ValueError(f"alpha must be > 0; got {alpha}")
    if num_iter < 1 or not tol > 0:
        raise ValueError(f"num_iter and tol must be positive; got {num_iter}, {tol}")
    d, n = y.shape
    if (n + (d if outliers else 0)) * n >= NUMBA_MIN_ENTRIES:
        from motion4d.segment._ssc_kernel import admm_step
    else:
        admm_step = _admm_step_numpy
        scratch = None
    with threadpool_limits(limits=1):
        gram = y.T @ y
        off = np.abs(gram)
        np.fill_diagonal(off, 0.0)
        if outliers:
            gamma = alpha / max(float(np.abs(y).sum(axis=0).max()), 1e-300)
            mu_z = float(np.maximum(off.max(axis=0), np.abs(y).max(axis=0) / gamma).min())
            # P^T Y = [Y^T Y; Y / gamma]
            pty = np.vstack([gram, y / gamma])
            pt = np.vstack([y.T, np.eye(d) / gamma])
        else:
            mu_z = float(off.max(axis=0).min())
            pty = gram
            pt = y.T
        mu1 = alpha / max(mu_z, 1e-300)
        rows = pt.shape[0]
        delta = np.zeros(rows)
        delta[:n] = 1.0

        mu2 = float(alpha)
        # mu2 M^-1 = (I + G G^T)^-1 with G = [sqrt(mu1 / mu2) P^T, d]
        cols = [np.sqrt(mu1 / mu2) * pt]
        if affine:
            cols.append(delta[:, None])
        g = np.hstack(cols)
        h = _woodbury_factor(g)
        rhs0 = (mu1 / mu2) * pty
        if affine:
            rhs0 += delta[:, None]
        p0 = rhs0 - h @ (g.T @ rhs0)  # M^-1 (mu1 P^T Y + mu2 d 1^T)
        q = delta - h @ (g.T @ delta) if affine else np.zeros(rows)
        gpt = g.T @ pt if outliers else None
        w = np.zeros((rows, n))  # C - U (U: scaled multiplier of Z = C)
        u = np.zeros((rows, n))
        r = np.zeros((rows, n))
        u3 = np.zeros(n)  # scaled multiplier of the affine constraint
        v = np.zeros((d, n))  # scaled multiplier of Y = P Z (outliers)
        for _ in range(num_iter):
            np.matmul(h, g.T @ w, out=r)
            if outliers:
                # + mu1 / mu2 (P^T V - H G^T P^T V)
                r -= (mu1 / mu2) * (pt @ v - h @ (gpt @ v))
            step = (p0, w, r, q, u3, u, 1.0 / mu2, n, n if affine else 0)
            if admm_step is _admm_step_numpy:
                scratch = scratch or (np.empty_like(w), np.empty_like(w))
                err, colsum = admm_step(*step, buffers=scratch)
            else:
                err, colsum = admm_step(*step)
            if affine:
                colsum -= 1.0
                u3 += colsum
                err = max(err, float(np.abs(colsum).max()))
            if outliers:
                resid = y - (y @ r[:n] + r[n:] / gamma)
                v += resid
                err = max(err, float(np.abs(resid).max()))
            if err < tol:
                break
        c = w + u
    return c[:n]


def _threshold_columns(c: np.ndarray, keep: float) -> np.ndarray:
    """Keep in each column the largest entries holding `keep` of its l1 norm."""
    if keep >= 1.0:
        return c
    mag = np.abs(c)
    order = np.argsort(-mag, axis=0)
    cum = np.cumsum(np.take_along_axis(mag, order, axis=0), axis=0)
    # per column, the number of leading entries whose sum first reaches keep * total
    count = (cum < keep * cum[-1][None, :]).sum(axis=0) + 1
    count[cum[-1] <= 0] = 0
    kept = np.arange(c.shape[0])[:, None] < count[None, :]
    out = np.zeros_like(c)
    np.put_along_axis(out, order, np.where(kept, np.take_along_axis(c, order, axis=0), 0.0), 0)
    return out


def ssc_affinity(
    y: np.ndarray,
    *,
    alpha: float = 800.0,
    affine: bool = True,
    outliers: bool = False,
    keep: float = 0.7,
    num_iter: int = 200,
    tol: float = 2e-4,
) -> np.ndarray:
    """The SSC affinity |C| + |C|^T of the columns of Y [1]_.

    The coefficients of `ssc_coefficients` are thresholded (each column keeps its
    largest entries holding `keep` of its l1 norm), every column is divided by its
    largest magnitude and the result symmetrized, as in the authors' code.

    Parameters
    ----------
    y : ndarray of shape (D, N)
        Data points as columns (complete).
    alpha, affine, outliers, num_iter, tol
        See `ssc_coefficients`.
    keep : float, default 0.7
        Fraction of each column's l1 norm kept (the authors' rho).

    Returns
    -------
    ndarray of shape (N, N), float64
        Symmetric, non-negative, zero diagonal.
    """
    c = ssc_coefficients(
        y, alpha=alpha, affine=affine, outliers=outliers, num_iter=num_iter, tol=tol
    )
    mag = np.abs(_threshold_columns(c, keep))
    colmax = mag.max(axis=0)
    mag /= np.where(colmax > 0, colmax, 1.0)[None, :]
    return mag + mag.T


def _complete(w: np.ndarray, k: int | None, max_motions: int) -> np.ndarray:
    """Fill missing entries by a rank-4k fit (4 affine dimensions per motion)."""
    rank = 4 * (max_motions if k is None else k)
    return complete_low_rank(w, int(min(rank, *w.shape)))


def segment_ssc(
    tracks: Tracks | np.ndarray,
    num_motions: int | None = None,
    *,
    alpha: float = 800.0,
    affine: bool = True,
    outliers: bool = False,
    keep: float = 0.7,
    num_iter: int = 200,
    max_motions: int = 4,
    geometric_model: str | None = GEOMETRIC_MODEL,
    geometric_weight: float = GEOMETRIC_WEIGHT,
    geometric_neighbours: int = GEOMETRIC_NEIGHBOURS,
    geometric_max_fit: float = 0.5,
    rng: int | np.random.Generator | None = None,
) -> SegmentationResult:
    """Segment trajectories by Sparse Subspace Clustering [1]_, with a geometric kernel.

    The SSC affinity (scaled to a maximum of 1) is added to `geometric_weight` times the
    k-nearest-neighbour graph (`geometric_neighbours`) of a two-view ordered residual
    kernel (`motion4d.segment.geometric_affinity`, also scaled to 1): the kernel addition
    of Xu, Cheong and Li [2]_, which groups trajectories by the two-view motion that
    explains them as well as by the subspace they span. The default weight, model and
    neighbourhood were chosen by leave-one-sequence-out on the Hopkins 155 development
    subset (benchmarks/hopkins155_loo.py); ``geometric_model=None`` is plain SSC.
    The kernel is skipped where its model does not explain the motion
    (`geometric_max_fit`).

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Trajectories; missing entries (NaN) are first filled by a rank-4k
        least-squares completion (`complete_low_rank`; 4 max_motions when k is
        estimated), as RSIM does.
    num_motions : int or None
        Number of motions; estimated from the SSC affinity (before the geometric
        kernel is added) by its relative eigengap
        (`motion4d.segment.eigengap_num_clusters`) when None.
    alpha : float, default 800.0
        Noise-term weight and ADMM penalty (see `ssc_coefficients`).
    affine : bool, default True
        Affine constraint 1^T C = 1^T.
    outliers : bool, default False
        Model sparse outlying entries (see `ssc_coefficients`).
    keep : float, default 0.7
        Fraction of each column's l1 norm kept when thresholding C (the
        reference implementation's rho).
    num_iter : int, default 200
        Maximum number of ADMM iterations.
    max_motions : int, default 4
        Largest number of motions considered when estimating it.
    geometric_model : {"affine", "homography"} or None
        Two-view model of the geometric kernel (a key of
        `motion4d.segment.geometric.GEOMETRIC_MODELS`); None for plain SSC.
    geometric_weight : float
        Weight of the geometric kernel relative to the SSC affinity (>= 0).
    geometric_neighbours : int
        Neighbours per trajectory kept in the geometric kernel's graph.
    geometric_max_fit : float, default 0.5
        The kernel is added only where its two-view model explains the motion:
        `GeometricKernel.fit` (transfer error at the kernel's cut relative to the
        typical displacement) at most this. Hopkins sequences give 0.01-0.38; 3-D bodies
        seen by an independent random affine camera in every frame (no two-view model
        holds) 0.3-0.8. It goes to ``info["geometric_fit"]``.
    rng : int, Generator or None
        Seeds the kernel's hypothesis sampling and spectral clustering's k-means.

    Returns
    -------
    SegmentationResult

    Raises
    ------
    ValueError
        If arguments are out of range (see also `measurement_matrix`).
    """
    w, k = prepare_tracks(tracks, num_motions)
    if not 0 < keep <= 1:
        raise ValueError(f"keep must be in (0, 1]; got {keep}")
    if not alpha > 0:
        raise ValueError(f"alpha must be > 0; got {alpha}")
    gen = np.random.default_rng(rng)
    n = w.shape[1]
    estimated = k is None
    if not np.isfinite(w).all():
        w = _complete(w, k, max_motions)
    if not geometric_weight >= 0:
        raise ValueError(f"geometric_weight must be >= 0; got {geometric_weight}")
    a = ssc_affinity(w, alpha=alpha, affine=affine, outliers=outliers, keep=keep, num_iter=num_iter)
    if k is None:  # from the SSC affinity: the combined one estimates k worse (LOO)
        k = eigengap_num_clusters(a, max_clusters=max_motions)
    info: dict = {"estimated_k": estimated}
    if geometric_model is not None and geometric_weight > 0 and k > 1:
        from motion4d.segment.geometric import geometric_kernel, knn_sparsify

        g, fit = geometric_kernel(w, model=geometric_model, rng=gen)
        info["geometric_fit"] = fit
        if fit <= geometric_max_fit:
            a = a / max(float(a.max()), 1e-300) + geometric_weight * knn_sparsify(
                g, geometric_neighbours
            ) / max(float(g.max()), 1e-300)
    if k == 1:
        return SegmentationResult(np.zeros(n, dtype=np.int64), 1, "ssc", affinity=a)
    labels, _ = spectral_labels(a, k, gen)
    return SegmentationResult(labels, k, "ssc", affinity=a, info=info)
