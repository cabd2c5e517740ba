"""Affine factorization of trajectory matrices (Tomasi-Kanade, Costeira-Kanade, missing data).

Under an affine camera the 2F x N measurement matrix of a rigid body is
W = M S + t 1^T, with M (2F x 3) the stacked camera-times-rotation rows, S
(3 x N) the shape and t (2F) the image translations: W has rank 4, and rank 3
once the row means (the centroid's trajectory) are removed. Tomasi and Kanade
[1]_ factor it by SVD and upgrade the affine solution to a Euclidean one with
the orthographic metric constraints. For several independently moving bodies
Costeira and Kanade [2]_ observed that the shape interaction matrix Q = V V^T
of the rank-r SVD W = U S V^T is zero between points of different bodies, so
sorting it into block-diagonal form segments the points. When tracks come and
go the row means are no longer the centroid's trajectory, so `affine_sfm` keeps
the translation in a rank-4 fit, factored with missing entries by alternation
and a damped-Newton refinement [3]_ [4]_.

References
----------
.. [1] C. Tomasi and T. Kanade, "Shape and Motion from Image Streams under
   Orthography: a Factorization Method", IJCV 9(2), 1992.
.. [2] J. Costeira and T. Kanade, "A Multibody Factorization Method for
   Independently Moving Objects", IJCV 29(3), 1998.
.. [3] A. M. Buchanan and A. W. Fitzgibbon, "Damped Newton Algorithms for Matrix
   Factorization with Missing Data", CVPR 2005 (alternation / ALS baseline).
.. [4] H.-Y. Shum, K. Ikeuchi and R. Reddy, "Principal Component Analysis with
   Missing Data and its Application to Polyhedral Object Modeling", TPAMI 17(9), 1995.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Factorization",
    "affine_factorization",
    "affine_sfm",
    "costeira_kanade",
    "missing_data_factorization",
    "shape_error",
    "shape_interaction_matrix",
    "tomasi_kanade",
]


@dataclass(frozen=True)
class Factorization:
    """Result of an affine or metric factorization W ~ M S + t 1^T.

    Falsy when the metric upgrade failed (``message`` says why); the affine
    factors are then still returned.

    Parameters
    ----------
    motion : ndarray of shape (2F, 3) (or (2F, 4) for an uncentered rank-4 fit)
        Motion matrix M.
    shape : ndarray of shape (3, N) (or (4, N))
        Shape S.
    translation : ndarray of shape (2F,)
        Image translation t (the row means; zeros for the rank-4 fit).
    residual : float
        RMS reprojection error of the fit per coordinate.
    singular_values : ndarray
        All singular values of the (centered) measurement matrix.
    metric : bool
        Whether the metric upgrade was applied.
    message : str
        Empty on success.
    """

    motion: np.ndarray
    shape: np.ndarray
    translation: np.ndarray
    residual: float
    singular_values: np.ndarray
    metric: bool = False
    message: str = ""

    def __bool__(self) -> bool:
        return not self.message

    def reproject(self) -> np.ndarray:
        """Return the fitted measurement matrix M S + t 1^T, shape (2F, N)."""
        return self.motion @ self.shape + self.translation[:, None]


def _check_w_shape(w: object, name: str = "W") -> np.ndarray:
    """A numeric (2F, N) measurement matrix as float64 (missing entries not checked)."""
    arr = np.asarray(w)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise TypeError(f"{name} must be a numeric (2F, N) array; got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if arr.ndim != 2 or arr.shape[0] < 2 or arr.shape[0] % 2:
        raise ValueError(f"{name} must have shape (2F, N); got {arr.shape}")
    return arr


def _check_w(w: object, name: str = "W") -> np.ndarray:
    arr = _check_w_shape(w, name)
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be complete and finite (factorization needs complete data)")
    return arr


def affine_factorization(w: np.ndarray, *, center: bool = True) -> Factorization:
    """Factor W into affine motion and shape by SVD (rank 3 centered, rank 4 otherwise).

    Parameters
    ----------
    w : ndarray of shape (2F, N)
        Complete measurement matrix (rows x1, y1, x2, y2, ...).
    center : bool, default True
        Remove the row means first and fit rank 3 [1]_; otherwise fit the
        uncentered matrix with rank 4 (translation folded into M's 4th column).

    Returns
    -------
    Factorization
        With ``metric=False``; M = U_r Sigma_r^1/2 and S = Sigma_r^1/2 V_r^T.

    Raises
    ------
    ValueError
        If `w` is not a complete (2F, N) matrix with N >= rank.
    """
    w = _check_w(w)
    rank = 3 if center else 4
    if min(w.shape) < rank:
        raise ValueError(f"W must be at least {rank} x {rank} for a rank-{rank} fit; got {w.shape}")
    t = w.mean(axis=1) if center else np.zeros(w.shape[0])
    wc = w - t[:, None]
    u, s, vt = np.linalg.svd(wc, full_matrices=False)
    root = np.sqrt(s[:rank])
    m = u[:, :rank] * root
    sh = root[:, None] * vt[:rank]
    res = float(np.sqrt(np.mean((wc - m @ sh) ** 2)))
    return Factorization(m, sh, t, res, s)


def _metric_upgrade(m: np.ndarray) -> tuple[np.ndarray | None, str]:
    """Find Q with (M Q) rows of each frame orthonormal (orthographic camera)."""

    def coeffs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        # a^T L b for symmetric L = [[l0 l1 l2], [l1 l3 l4], [l2 l4 l5]]
        return np.array(
            [
                a[0] * b[0],
                a[0] * b[1] + a[1] * b[0],
                a[0] * b[2] + a[2] * b[0],
                a[1] * b[1],
                a[1] * b[2] + a[2] * b[1],
                a[2] * b[2],
            ]
        )

    rows, rhs = [], []
    for f in range(m.shape[0] // 2):
        i, j = m[2 * f], m[2 * f + 1]
        rows += [coeffs(i, i), coeffs(j, j), coeffs(i, j)]
        rhs += [1.0, 1.0, 0.0]
    sol, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    l_mat = np.array([[sol[0], sol[1], sol[2]], [sol[1], sol[3], sol[4]], [sol[2], sol[4], sol[5]]])
    vals, vecs = np.linalg.eigh(l_mat)
    if vals.max() <= 0:
        return None, "metric upgrade failed: the metric matrix L has no positive eigenvalue"
    msg = ""
    if vals.min() <= 1e-12 * vals.max():
        msg = "metric upgrade degenerate: L is not positive definite (clipped)"
        vals = np.maximum(vals, 1e-12 * vals.max())
    q = vecs * np.sqrt(vals)
    return q, msg


def tomasi_kanade(w: np.ndarray, *, metric_upgrade: bool = True) -> Factorization:
    """Tomasi-Kanade factorization with orthographic metric upgrade [1]_.

    The centered W is factored with rank 3 (`affine_factorization`); the
    upgrade finds the symmetric L = Q Q^T for which every frame's rows i_f, j_f
    of M satisfy i^T L i = j^T L j = 1 and i^T L j = 0 (linear least squares in
    the 6 entries of L), then M <- M Q and S <- Q^-1 S.

    Parameters
    ----------
    w : ndarray of shape (2F, N)
        Complete measurement matrix of one rigid body.
    metric_upgrade : bool, default True
        Apply the orthographic metric upgrade.

    Returns
    -------
    Factorization
        Falsy with a message when L is not positive definite (data not
        orthographic, or degenerate motion); shape and motion are then only
        defined up to an affine transformation. The recovered shape is unique
        up to a rotation (and a reflection).

    Raises
    ------
    ValueError
        If `w` is not a complete (2F, N) matrix with at least 3 points.
    """
    fac = affine_factorization(w, center=True)
    if not metric_upgrade:
        return fac
    if fac.motion.shape[0] < 4:
        return Factorization(
            fac.motion,
            fac.shape,
            fac.translation,
            fac.residual,
            fac.singular_values,
            message="metric upgrade needs at least 2 frames",
        )
    q, msg = _metric_upgrade(fac.motion)
    if q is None:
        return Factorization(
            fac.motion, fac.shape, fac.translation, fac.residual, fac.singular_values, message=msg
        )
    m = fac.motion @ q
    s = np.linalg.solve(q, fac.shape)
    return Factorization(m, s, fac.translation, fac.residual, fac.singular_values, True, msg)


def shape_interaction_matrix(w: np.ndarray, *, rank: int) -> np.ndarray:
    """The shape interaction matrix Q = V_r V_r^T of Costeira and Kanade [2]_.

    Parameters
    ----------
    w : ndarray of shape (2F, N)
        Complete measurement matrix.
    rank : int
        Rank r of the SVD (4 per independent motion, uncentered).

    Returns
    -------
    ndarray of shape (N, N)
        Q_ij = 0 (noise-free) when points i and j move independently.
    """
    w = _check_w(w)
    if not 1 <= rank <= min(w.shape):
        raise ValueError(f"rank must be in [1, {min(w.shape)}]; got {rank}")
    _, _, vt = np.linalg.svd(w, full_matrices=False)
    v = vt[:rank].T
    return v @ v.T


def _greedy_order(e: np.ndarray) -> np.ndarray:
    """Costeira-Kanade greedy reordering of an energy matrix into block-diagonal form."""
    n = e.shape[0]
    order = [int(np.argmax(e.sum(axis=1)))]
    used = np.zeros(n, dtype=bool)
    used[order[0]] = True
    link = e[order[0]].copy()  # energy between each point and the ordered set
    for _ in range(n - 1):
        cand = np.where(used, -np.inf, link)
        j = int(np.argmax(cand))
        order.append(j)
        used[j] = True
        link += e[j]
    return np.array(order)


def _best_blocks(e: np.ndarray, k: int) -> list[int]:
    """Split an ordered energy matrix into k contiguous blocks maximizing within-block energy."""
    n = e.shape[0]
    p = np.zeros((n + 1, n + 1))
    p[1:, 1:] = np.cumsum(np.cumsum(e, axis=0), axis=1)  # p[i, j] = e[:i, :j].sum()
    diag = np.diag(p)
    best = np.full((k + 1, n + 1), -np.inf)
    arg = np.zeros((k + 1, n + 1), dtype=int)
    best[0, 0] = 0.0
    for g in range(1, k + 1):
        for b in range(g, n + 1):
            a = np.arange(g - 1, b)
            vals = best[g - 1, a] + diag[b] - p[a, b] - p[b, a] + diag[a]
            i = int(np.argmax(vals))
            best[g, b] = vals[i]
            arg[g, b] = a[i]
    cuts, b = [], n
    for g in range(k, 0, -1):
        b = int(arg[g, b])
        cuts.append(b)
    return [*sorted(cuts)[1:], n]


def costeira_kanade(
    w: np.ndarray, num_motions: int, *, rank: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Multi-body factorization: block-diagonalize the shape interaction matrix [2]_.

    The points are reordered greedily (each step appends the point with the
    largest interaction energy sum_i Q_ij^2 with the points already ordered),
    and the ordered Q^2 is cut into `num_motions` contiguous blocks maximizing
    the energy inside the blocks (dynamic programming).

    Parameters
    ----------
    w : ndarray of shape (2F, N)
        Complete measurement matrix.
    num_motions : int
        Number of independent motions k.
    rank : int or None
        Rank of the SVD; 4k (capped by the data size) when None.

    Returns
    -------
    labels : ndarray of shape (N,), int64
        Body of each point, 0..k-1.
    q : ndarray of shape (N, N)
        The shape interaction matrix used.

    Raises
    ------
    ValueError
        If `w` is incomplete or `num_motions` is out of range.
    """
    w = _check_w(w)
    n = w.shape[1]
    if isinstance(num_motions, bool) or not isinstance(num_motions, (int, np.integer)):
        raise TypeError(f"num_motions must be an int; got {num_motions!r}")
    if not 1 <= num_motions <= n:
        raise ValueError(
            f"num_motions must be in [1, {n}] (the number of points); got {num_motions}"
        )
    r = int(min(4 * num_motions if rank is None else rank, *w.shape))
    q = shape_interaction_matrix(w, rank=r)
    e = q**2
    order = _greedy_order(e)
    bounds = _best_blocks(e[np.ix_(order, order)], int(num_motions))
    labels = np.empty(n, dtype=np.int64)
    start = 0
    for g, stop in enumerate(bounds):
        labels[order[start:stop]] = g
        start = stop
    return labels, q


def _check_w_missing(w: object) -> tuple[np.ndarray, np.ndarray]:
    """(2F, N) matrix with NaN for missing entries; x and y of a point vanish together."""
    arr = _check_w_shape(w)
    if np.isinf(arr).any():
        raise ValueError("W has infinite entries (mark missing entries with NaN)")
    known = np.isfinite(arr)
    pair = known[0::2] & known[1::2]
    if (known[0::2] != known[1::2]).any():
        raise ValueError("W has points with one coordinate missing (x and y go together)")
    if (pair.sum(axis=0) < 2).any():
        raise ValueError("every point must be seen in at least 2 frames")
    return arr, known


def missing_data_factorization(
    w: np.ndarray,
    *,
    rank: int = 4,
    num_iter: int = 500,
    tol: float = 1e-12,
    damping: float = 1e-9,
    method: str = "damped-newton",
) -> tuple[np.ndarray, np.ndarray, float]:
    """Rank-r factorization W ~ M S of a matrix with missing entries (NaN).

    Alternating least squares [3]_ [4]_: with M fixed each column of S solves a small
    least-squares problem on its observed rows, with S fixed each row of M on its
    observed columns; the cost sum over observed entries of (W - M S)^2 decreases
    monotonically. Initialised from the SVD of W with missing entries filled by the
    row means. A tiny ridge `damping` keeps the per-row systems well posed. ALS is
    known to crawl along flat valleys ([3]_), so ``method="damped-newton"`` follows
    a few alternations with a joint Levenberg-Marquardt-type minimisation over (M, S)
    (scipy's trust-region least squares with the sparse analytic Jacobian), the damped
    Newton family that [3]_ found to converge where alternation stalls.

    Parameters
    ----------
    w : ndarray of shape (m, n)
        Matrix with NaN at missing entries.
    rank : int, default 4
        Rank r (4 for an affine camera with translation).
    num_iter : int, default 500
        Maximum number of alternations.
    tol : float, default 1e-12
        Stop when the relative decrease of the cost is below this.
    damping : float, default 1e-9
        Ridge added to the normal equations, relative to their trace.
    method : {"damped-newton", "als"}, default "damped-newton"
        Joint refinement after 20 alternations, or alternation only.

    Returns
    -------
    m : ndarray of shape (m, r)
    s : ndarray of shape (r, n)
    rms : float
        RMS residual over the observed entries.
    """
    from motion4d._validate import check_choice

    check_choice(method, ("damped-newton", "als"), "method")
    a = np.asarray(w, dtype=np.float64)
    known = np.isfinite(a)
    r = int(rank)
    if not 1 <= r <= min(a.shape):
        raise ValueError(f"rank must be in [1, {min(a.shape)}]; got {rank}")
    filled = np.where(known, a, np.nanmean(np.where(known, a, np.nan), axis=1, keepdims=True))
    u, sv, vt = np.linalg.svd(filled, full_matrices=False)
    m = u[:, :r] * np.sqrt(sv[:r])
    s = np.sqrt(sv[:r])[:, None] * vt[:r]
    z = np.where(known, a, 0.0)
    kf = known.astype(np.float64)
    prev = np.inf
    eye = np.eye(r)
    n_alt = int(num_iter) if method == "als" else min(20, int(num_iter))
    for _ in range(n_alt):
        # S given M: for each column j, (M_o^T M_o) s_j = M_o^T w_o
        g = np.einsum("ij,ik,il->jkl", kf, m, m)  # (n, r, r)
        b = (m.T @ z).T  # (n, r)
        g += damping * np.trace(g, axis1=1, axis2=2)[:, None, None] * eye + 1e-300 * eye
        s = np.linalg.solve(g, b[..., None])[..., 0].T
        g = np.einsum("ij,kj,lj->ikl", kf, s, s)  # (m, r, r)
        b = z @ s.T
        g += damping * np.trace(g, axis1=1, axis2=2)[:, None, None] * eye + 1e-300 * eye
        m = np.linalg.solve(g, b[..., None])[..., 0]
        cost = float(np.sum((known * (z - m @ s)) ** 2))
        if prev - cost <= tol * max(prev, 1e-300) or cost <= 1e-28 * max(1.0, float(np.sum(z**2))):
            prev = cost
            break
        prev = cost
    if method == "damped-newton" and prev > 1e-28 * max(1.0, float(np.sum(z**2))):
        m, s, prev = _joint_refine(z, known, m, s, int(num_iter))
    rms = float(np.sqrt(prev / max(int(known.sum()), 1)))
    return m, s, rms


def _joint_refine(
    z: np.ndarray, known: np.ndarray, m: np.ndarray, s: np.ndarray, max_nfev: int
) -> tuple[np.ndarray, np.ndarray, float]:
    """Minimise sum over observed (i, j) of (w_ij - m_i . s_j)^2 jointly (sparse Jacobian)."""
    from scipy import sparse
    from scipy.optimize import least_squares

    rows, cols = np.nonzero(known)
    mm, r = m.shape
    n = s.shape[1]
    target = z[rows, cols]
    k = len(rows)
    obs = np.repeat(np.arange(k), 2 * r)
    idx_m = rows[:, None] * r + np.arange(r)[None, :]
    idx_s = mm * r + cols[:, None] * r + np.arange(r)[None, :]
    jcols = np.concatenate([idx_m, idx_s], axis=1).ravel()

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return x[: mm * r].reshape(mm, r), x[mm * r :].reshape(n, r)

    def fun(x: np.ndarray) -> np.ndarray:
        mi, sj = unpack(x)
        return np.einsum("kr,kr->k", mi[rows], sj[cols]) - target

    def jac(x: np.ndarray) -> sparse.csr_matrix:
        mi, sj = unpack(x)
        vals = np.concatenate([sj[cols], mi[rows]], axis=1).ravel()
        return sparse.csr_matrix((vals, (obs, jcols)), shape=(k, (mm + n) * r))

    x0 = np.concatenate([m.ravel(), s.T.ravel()])
    sol = least_squares(
        fun, x0, jac=jac, method="trf", tr_solver="lsmr", x_scale="jac",
        max_nfev=max(10, max_nfev), ftol=1e-15, xtol=1e-15, gtol=1e-15,
    )  # fmt: skip
    mi, sj = unpack(sol.x)
    return mi, sj.T, float(np.sum(sol.fun**2))


def _split_translation(m4: np.ndarray, s4: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Turn a rank-4 fit M4 S4 into A X + t with a homogeneous last shape row of ones.

    Finds c with c^T S4 = 1^T (least squares) and an invertible G whose last row is c^T;
    G S4 = [X; 1] and M4 G^-1 = [A | t].
    """
    c, *_ = np.linalg.lstsq(s4.T, np.ones(s4.shape[1]), rcond=None)
    _, _, vt = np.linalg.svd(c[None, :])
    g = np.vstack([vt[1:], c])  # rows 0..2 span the complement of c
    sh = g @ s4
    mg = m4 @ np.linalg.inv(g)
    return mg[:, :3], sh[:3], mg[:, 3]


def affine_sfm(
    w: np.ndarray,
    *,
    camera: str = "orthographic",
    num_iter: int = 500,
) -> Factorization:
    """Affine structure from motion keeping translation (rank 4), with missing data.

    The uncentered W = [A | t] [X; 1] has rank 4; with tracks that come and go the row
    means are not the centroid's trajectory, so the translation is kept in the rank-4
    model: complete W is factored by SVD, incomplete W (NaN entries) by
    `missing_data_factorization`. The fit is then split into cameras A, translations t
    and points X (`_split_translation`), and for ``camera="orthographic"`` upgraded to
    Euclidean with the Tomasi-Kanade metric constraints [1]_.

    Parameters
    ----------
    w : ndarray of shape (2F, N)
        Measurements (rows x1, y1, x2, y2, ...), NaN where a point is not seen.
    camera : {"orthographic", "affine"}, default "orthographic"
        "affine" stops at the affine reconstruction.
    num_iter : int, default 500
        Alternations of the missing-data solver.

    Returns
    -------
    Factorization
        motion (2F, 3), shape (3, N), translation (2F,), residual = RMS over the
        observed entries. Falsy with a message when the metric upgrade failed.

    Raises
    ------
    ValueError
        If `w` has the wrong shape, infinite entries, half-missing points, points seen
        in fewer than 2 frames, or `camera` is unknown.
    """
    from motion4d._validate import check_choice

    check_choice(camera, ("orthographic", "affine"), "camera")
    arr, known = _check_w_missing(w)
    if min(arr.shape) < 4:
        raise ValueError(f"W must be at least 4 x 4 for a rank-4 fit; got {arr.shape}")
    if known.all():
        u, sv, vt = np.linalg.svd(arr, full_matrices=False)
        m4, s4 = u[:, :4] * np.sqrt(sv[:4]), np.sqrt(sv[:4])[:, None] * vt[:4]
    else:
        m4, s4, _ = missing_data_factorization(arr, rank=4, num_iter=num_iter)
        sv = np.linalg.svd(m4 @ s4, compute_uv=False)
    a, x, t = _split_translation(m4, s4)
    msg = ""
    metric = False
    if camera == "orthographic":
        q, msg = _metric_upgrade(a) if a.shape[0] >= 4 else (None, "metric upgrade needs 2 frames")
        if q is not None:
            a, x, metric = a @ q, np.linalg.solve(q, x), True
    res = np.where(known, arr - (a @ x + t[:, None]), 0.0)
    rms = float(np.sqrt(np.sum(res**2) / known.sum()))
    return Factorization(a, x, t, rms, sv, metric, msg)


def shape_error(estimate: object, truth: object) -> float:
    """Relative 3D shape error after the best orthogonal alignment.

    Both shapes are centred, `estimate` is rotated (or reflected: an affine or orthographic
    factorization recovers the shape only up to a reflection) onto `truth` by orthogonal
    Procrustes, and the residual is divided by the norm of the centred truth.

    Parameters
    ----------
    estimate, truth : array_like of shape (3, N)

    Returns
    -------
    float
        ``||Q a - b|| / ||b||`` with a, b the centred shapes and Q the best orthogonal matrix.

    Raises
    ------
    ValueError
        If the shapes are not both (3, N) with the same N, or the truth is degenerate.
    """
    a = np.asarray(estimate, dtype=np.float64)
    b = np.asarray(truth, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != 3 or a.shape != b.shape:
        raise ValueError(f"shapes must both be (3, N); got {a.shape} and {b.shape}")
    a = a - a.mean(axis=1, keepdims=True)
    b = b - b.mean(axis=1, keepdims=True)
    norm = np.linalg.norm(b)
    if not norm > 0:
        raise ValueError("the true shape is a single point")
    u, _, vt = np.linalg.svd(b @ a.T)
    return float(np.linalg.norm(u @ vt @ a - b) / norm)
