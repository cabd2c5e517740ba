"""Smooth camera paths for video stabilization: Gaussian filtering and L1-optimal paths.

A camera path is described by the inter-frame motions ``F_t`` (3 x 3, mapping pixel
coordinates of frame t to frame t-1, ``F_0 = I``) whose products ``C_t = F_1 ... F_t``
map frame t to frame 0. Both smoothers return per-frame *update transforms* ``B_t``
(3 x 3) that map coordinates of the stabilized frame t (the crop window) into the input
frame t; the stabilized path is ``P_t = C_t B_t``.

`l1_optimal_updates` solves the linear program of Grundmann, Kwatra and Essa [1]_:
minimise ``w1 |D P|_1 + w2 |D^2 P|_1 + w3 |D^3 P|_1`` over affine (or similarity, or
translation) updates B_t, subject to the proximity constraints on B_t's linear part and
to the inclusion constraint that the four corners of the crop window, mapped by B_t,
stay inside frame t (so no black border ever enters the crop). With
``R_t = F_{t+1} B_{t+1} - B_t`` (the first difference of P up to the factor C_t, eq. 6
of [1]_), the second and third differences are ``R_{t+1} - R_t`` and
``R_{t+2} - 2 R_{t+1} + R_t``; all are linear in the six parameters
``p_t = (dx, dy, a, b, c, d)`` of ``B_t = [[a, b, dx], [c, d, dy], [0, 0, 1]]``, so slack
variables ``e`` with ``-e <= R <= e`` turn the L1 objective into an LP, solved with
HiGHS through `scipy.optimize.linprog`.

`gaussian_path_updates` filters the entries of C_t with a Gaussian of standard deviation
`sigma` frames (the classic low-pass path of Matsushita et al. [2]_) and, for the crop
border mode, shrinks each update towards the identity just enough for the crop window
to stay inside the frame.

References
----------
.. [1] M. Grundmann, V. Kwatra, I. Essa, "Auto-directed video stabilization with robust
   L1 optimal camera paths", CVPR 2011.
.. [2] Y. Matsushita, E. Ofek, W. Ge, X. Tang, H.-Y. Shum, "Full-frame video
   stabilization with motion inpainting", IEEE TPAMI 28(7), 2006.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from motion4d._validate import check_choice, check_positive

__all__ = [
    "PATH_MODELS",
    "crop_window",
    "cumulative_path",
    "gaussian_path_updates",
    "l1_optimal_updates",
    "limit_to_crop",
]

PATH_MODELS = ("translation", "similarity", "affine")

# Grundmann et al. 2011, section 3: derivative weights and the per-parameter weights
# c = (1, 1, 100, 100, 100, 100) that favour translation over changes of the linear part.
_W_DERIV = (10.0, 1.0, 100.0)
_W_PARAM = np.array([1.0, 1.0, 100.0, 100.0, 100.0, 100.0])


def crop_window(width: int, height: int, crop_ratio: float) -> np.ndarray:
    """Corners (x, y) of the centred crop window of `crop_ratio` times the frame size.

    Returns
    -------
    ndarray of shape (4, 2), float64
        Top-left, top-right, bottom-right, bottom-left.
    """
    r = float(crop_ratio)
    x0, y0 = 0.5 * (1.0 - r) * width, 0.5 * (1.0 - r) * height
    x1, y1 = width - x0, height - y0
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def cumulative_path(motions: np.ndarray) -> np.ndarray:
    """Products ``C_t = F_1 F_2 ... F_t`` of inter-frame motions (``C_0 = F_0``).

    Parameters
    ----------
    motions : ndarray of shape (T, 3, 3)
        ``F_t`` maps frame t to frame t-1 (``F_0`` is normally the identity).

    Returns
    -------
    ndarray of shape (T, 3, 3), float64
        Normalised so that ``C_t[2, 2] = 1``.
    """
    f = np.asarray(motions, dtype=np.float64)
    out = np.empty_like(f)
    acc = np.eye(3)
    for t in range(len(f)):
        acc = acc @ f[t] if t else f[0].copy()
        acc = acc / acc[2, 2]
        out[t] = acc
    return out


def _inside(m: np.ndarray, corners: np.ndarray, width: int, height: int, tol: float) -> bool:
    h = np.c_[corners, np.ones(len(corners))] @ m.T
    xy = h[:, :2] / h[:, 2:3]
    return bool(
        (xy[:, 0] >= -tol).all()
        and (xy[:, 0] <= width + tol).all()
        and (xy[:, 1] >= -tol).all()
        and (xy[:, 1] <= height + tol).all()
    )


def limit_to_crop(
    update: np.ndarray, corners: np.ndarray, width: int, height: int, *, num_steps: int = 12
) -> np.ndarray:
    """Shrink `update` towards the identity until it maps `corners` inside the frame.

    Bisection on ``alpha`` in ``(1 - alpha) I + alpha B``; the identity always keeps a
    centred crop window inside, so a valid transform is always found.

    Returns
    -------
    ndarray of shape (3, 3)
    """
    b = np.asarray(update, dtype=np.float64)
    if _inside(b, corners, width, height, 1e-6):
        return b
    lo, hi = 0.0, 1.0
    eye = np.eye(3)
    for _ in range(num_steps):
        mid = 0.5 * (lo + hi)
        if _inside((1 - mid) * eye + mid * b, corners, width, height, 1e-6):
            lo = mid
        else:
            hi = mid
    return (1 - lo) * eye + lo * b


def gaussian_path_updates(
    path: np.ndarray,
    *,
    sigma: float,
    centre: int | None = None,
) -> np.ndarray:
    """Updates ``B_t = C_t^{-1} P_t`` of the Gaussian-filtered path.

    Parameters
    ----------
    path : ndarray of shape (N, 3, 3)
        Camera path C over a window of frames (any common reference frame).
    sigma : float
        Standard deviation of the temporal Gaussian, frames; the kernel is truncated at
        ``3 sigma`` and the window is padded by repeating its end frames.
    centre : int, optional
        Only return the update of this frame (shape (3, 3)); all frames by default.

    Returns
    -------
    ndarray of shape (N, 3, 3) or (3, 3)
    """
    sigma = check_positive(sigma, "sigma")
    c = np.asarray(path, dtype=np.float64)
    n = len(c)
    radius = int(np.ceil(3.0 * sigma))
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    k /= k.sum()
    idx = np.arange(n) if centre is None else np.array([centre])
    taps = np.clip(idx[:, None] + np.arange(-radius, radius + 1)[None, :], 0, n - 1)
    smooth = np.einsum("k,nkij->nij", k, c[taps])
    out = np.linalg.solve(c[idx], smooth)
    out /= out[:, 2:3, 2:3]
    return out[0] if centre is not None else out


def _product_operator(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """L, k with ``params(F B) = L params(B) + k`` for p = (dx, dy, a, b, c, d)."""
    f11, f12, f13 = f[0]
    f21, f22, f23 = f[1]
    lin = np.array(
        [
            [f11, f12, 0, 0, 0, 0],
            [f21, f22, 0, 0, 0, 0],
            [0, 0, f11, 0, f12, 0],
            [0, 0, 0, f11, 0, f12],
            [0, 0, f21, 0, f22, 0],
            [0, 0, 0, f21, 0, f22],
        ],
        dtype=np.float64,
    )
    return lin, np.array([f13, f23, 0.0, 0.0, 0.0, 0.0])


def _params_to_matrix(p: np.ndarray) -> np.ndarray:
    out = np.zeros((len(p), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = p[:, 2], p[:, 3], p[:, 0]
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = p[:, 4], p[:, 5], p[:, 1]
    out[:, 2, 2] = 1.0
    return out


def _matrix_to_params(m: np.ndarray) -> np.ndarray:
    m = np.asarray(m, dtype=np.float64).reshape(-1, 3, 3)
    return np.stack(
        [m[:, 0, 2], m[:, 1, 2], m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1]], axis=1
    )


def _difference(rows: int) -> sparse.csr_matrix:
    """Block first difference (rows - 1) x rows, each block the 6 x 6 identity."""
    d = sparse.diags([-np.ones(rows - 1), np.ones(rows - 1)], [0, 1], shape=(rows - 1, rows))
    return sparse.kron(d, sparse.identity(6), format="csr")


def l1_optimal_updates(
    motions: np.ndarray,
    width: int,
    height: int,
    *,
    crop_ratio: float = 0.9,
    model: str = "similarity",
    fixed: np.ndarray | None = None,
    weights: tuple[float, float, float] = _W_DERIV,
    scale_bounds: tuple[float, float] = (0.9, 1.1),
) -> np.ndarray:
    """L1-optimal camera path updates of Grundmann, Kwatra and Essa [1]_.

    Parameters
    ----------
    motions : ndarray of shape (N, 3, 3)
        ``motions[t]`` maps frame t of the window to frame t-1 (``motions[0]`` unused).
        Only the affine part (first two rows) enters the LP.
    width, height : int
        Frame size.
    crop_ratio : float, default 0.9
        Side of the centred crop window over the frame side, in (0, 1].
    model : {"similarity", "affine", "translation"}, default "similarity"
        Degrees of freedom of the updates B_t.
    fixed : ndarray of shape (M, 3, 3), optional
        Updates of the first M frames, held fixed (the overlap with the previous window
        when a long video is solved in windows).
    weights : (float, float, float), default (10, 1, 100)
        ``w1, w2, w3`` of the first, second and third derivatives (the paper's values).
    scale_bounds : (float, float), default (0.9, 1.1)
        Bounds of the diagonal entries a, d of B_t (the paper's proximity bounds).
        Values of a, d below 1 shrink the window taken from the frame, i.e. zoom in
        beyond `crop_ratio`; a lower bound of 1 keeps the stated crop ratio.

    Returns
    -------
    ndarray of shape (N, 3, 3), float64
        Update transforms B_t (crop window coordinates to frame t).

    Raises
    ------
    ValueError
        If the linear program cannot be solved (it is always feasible: B = I).

    Notes
    -----
    Proximity constraints of [1]_ (section 3.2): ``0.9 <= a, d <= 1.1``,
    ``-0.1 <= b, c <= 0.1``, ``-0.05 <= b + c <= 0.05``, ``-0.1 <= a - d <= 0.1``.
    Inclusion: the four crop-window corners ``c_i`` satisfy
    ``(0, 0) <= B_t c_i <= (width, height)``.
    """
    from scipy.optimize import linprog

    check_choice(model, PATH_MODELS, "path model")
    f = np.asarray(motions, dtype=np.float64)
    n = len(f)
    if n < 1:
        raise ValueError("motions must hold at least one frame")
    f = f / f[:, 2:3, 2:3]
    corners = crop_window(width, height, crop_ratio)
    nf = 0 if fixed is None else len(fixed)
    if n == 1 and nf:
        return np.asarray(fixed, dtype=np.float64)[:1]
    nv = 6 * n
    # first differences R_t = L_{t+1} p_{t+1} + k_{t+1} - p_t, t = 0 .. n-2

    rows_g = []
    if n >= 2:
        lins, ks = zip(*(_product_operator(f[t + 1]) for t in range(n - 1)), strict=True)
        g = sparse.hstack(
            [
                sparse.csr_matrix((6 * (n - 1), 6)),
                sparse.block_diag(lins, format="csr"),
            ]
        ) - sparse.hstack([sparse.identity(6 * (n - 1)), sparse.csr_matrix((6 * (n - 1), 6))])
        g = g.tocsr()
        k1 = np.concatenate(ks)
        for order in range(3):
            m = n - 1 - order
            if m < 1:
                break
            if order:
                dm = _difference(m + 1)
                g, k1 = dm @ g, dm @ k1
            rows_g.append((g, k1, weights[order]))
    num_slack = sum(gg.shape[0] for gg, _, _ in rows_g)
    nx = nv + num_slack
    cost = np.zeros(nx)
    a_rows, b_rows = [], []
    off = nv
    for gg, kk, w in rows_g:
        m = gg.shape[0]
        cost[off : off + m] = w * np.tile(_W_PARAM, m // 6)
        eye = sparse.identity(m, format="csr")
        pad_l = sparse.csr_matrix((m, off - nv))
        pad_r = sparse.csr_matrix((m, nx - off - m))
        # G p + k - e <= 0 and -G p - k - e <= 0
        a_rows.append(sparse.hstack([gg, pad_l, -eye, pad_r]))
        b_rows.append(-kk)
        a_rows.append(sparse.hstack([-gg, pad_l, -eye, pad_r]))
        b_rows.append(kk)
        off += m
    # per-frame rows on p_t = (dx, dy, a, b, c, d): proximity on b + c and a - d, then
    # inclusion of the 4 corners (x and y), each as an upper and a lower bound
    tol = 1e-6  # slack for fixed updates from a previous window
    block, bound = [], []
    for coef, lim in (((0, 0, 0, 1, 1, 0), 0.05), ((0, 0, 1, 0, 0, -1), 0.1)):
        block += [coef, tuple(-v for v in coef)]
        bound += [lim, lim]
    for cx, cy in corners:
        rx, ry = (1.0, 0, cx, cy, 0, 0), (0, 1.0, 0, 0, cx, cy)
        block += [rx, tuple(-v for v in rx), ry, tuple(-v for v in ry)]
        bound += [width + tol, tol, height + tol, tol]
    per_frame = sparse.kron(sparse.identity(n), sparse.csr_matrix(np.array(block, float)))
    a_rows.append(sparse.hstack([per_frame, sparse.csr_matrix((per_frame.shape[0], nx - nv))]))
    b_rows.append(np.tile(bound, n))
    a_ub = sparse.vstack(a_rows, format="csr")
    b_ub = np.concatenate(b_rows)
    lower = np.full(nx, -np.inf)
    upper = np.full(nx, np.inf)
    lower[nv:] = 0.0
    for j in (2, 5):
        lower[j:nv:6], upper[j:nv:6] = scale_bounds
    for j in (3, 4):
        lower[j:nv:6], upper[j:nv:6] = -0.1, 0.1
    a_eq, b_eq = None, None
    if model == "similarity":  # a = d and b = -c
        eq_block = sparse.csr_matrix(np.array([[0, 0, 1.0, 0, 0, -1.0], [0, 0, 0, 1.0, 1.0, 0]]))
        a_eq = sparse.hstack(
            [sparse.kron(sparse.identity(n), eq_block), sparse.csr_matrix((2 * n, nx - nv))]
        ).tocsr()
        b_eq = np.zeros(2 * n)
    elif model == "translation":
        for j, v in ((2, 1.0), (3, 0.0), (4, 0.0), (5, 1.0)):
            lower[j:nv:6] = upper[j:nv:6] = v
    if nf:
        p_fixed = _matrix_to_params(np.asarray(fixed)[:n])
        lower[: 6 * len(p_fixed)] = p_fixed.ravel()
        upper[: 6 * len(p_fixed)] = p_fixed.ravel()
    res = linprog(
        cost,
        A_ub=a_ub,
        b_ub=b_ub,
        A_eq=a_eq,
        b_eq=b_eq,
        bounds=np.c_[lower, upper],
        method="highs",
    )
    if res.status != 0 or res.x is None:
        raise ValueError(f"L1 camera path: the linear program failed ({res.message})")
    return _params_to_matrix(res.x[:nv].reshape(n, 6))
