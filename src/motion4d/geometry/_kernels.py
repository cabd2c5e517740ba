"""Numba kernels for the hot loops of RANSAC (tested against the numpy references)."""

from __future__ import annotations

import numba
import numpy as np

_TRIPLES = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])


@numba.njit(cache=True, fastmath=False)
def transfer_err(
    mats: np.ndarray, src: np.ndarray, dst: np.ndarray
) -> np.ndarray:  # pragma: no cover
    """Transfer errors (px) of (B, 3, 3) matrices on (N, 2) points -> (B, N); inf at infinity."""
    b = mats.shape[0]
    n = src.shape[0]
    out = np.empty((b, n))
    for k in range(b):
        h = mats[k]
        for i in range(n):
            x = src[i, 0]
            y = src[i, 1]
            w = h[2, 0] * x + h[2, 1] * y + h[2, 2]
            if w == 0.0:
                out[k, i] = np.inf
                continue
            du = (h[0, 0] * x + h[0, 1] * y + h[0, 2]) / w - dst[i, 0]
            dv = (h[1, 0] * x + h[1, 1] * y + h[1, 2]) / w - dst[i, 1]
            r = np.sqrt(du * du + dv * dv)
            out[k, i] = r if np.isfinite(r) else np.inf
    return out


@numba.njit(cache=True)
def sampson_err(
    mats: np.ndarray, src: np.ndarray, dst: np.ndarray
) -> np.ndarray:  # pragma: no cover
    """Sampson distances (pixels) of (B, 3, 3) fundamental matrices -> (B, N); inf if undefined."""
    b = mats.shape[0]
    n = src.shape[0]
    out = np.empty((b, n))
    for k in range(b):
        f = mats[k]
        for i in range(n):
            x0 = src[i, 0]
            y0 = src[i, 1]
            x1 = dst[i, 0]
            y1 = dst[i, 1]
            a0 = f[0, 0] * x0 + f[0, 1] * y0 + f[0, 2]
            a1 = f[1, 0] * x0 + f[1, 1] * y0 + f[1, 2]
            a2 = f[2, 0] * x0 + f[2, 1] * y0 + f[2, 2]
            b0 = f[0, 0] * x1 + f[1, 0] * y1 + f[2, 0]
            b1 = f[0, 1] * x1 + f[1, 1] * y1 + f[2, 1]
            num = x1 * a0 + y1 * a1 + a2
            den = a0 * a0 + a1 * a1 + b0 * b0 + b1 * b1
            if den > 0.0:
                r = abs(num) / np.sqrt(den)
                out[k, i] = r if np.isfinite(r) else np.inf
            else:
                out[k, i] = np.inf
    return out


@numba.njit(cache=True)
def _hartley(p: np.ndarray) -> tuple[float, float, float]:  # pragma: no cover
    """Centroid (cx, cy) and scale s of Hartley's normalisation of (n, 2) points."""
    n = p.shape[0]
    cx = 0.0
    cy = 0.0
    for i in range(n):
        cx += p[i, 0]
        cy += p[i, 1]
    cx /= n
    cy /= n
    d = 0.0
    for i in range(n):
        d += np.sqrt((p[i, 0] - cx) ** 2 + (p[i, 1] - cy) ** 2)
    d /= n
    s = np.sqrt(2.0) / d if d > 0.0 else 1.0
    return cx, cy, s


@numba.njit(cache=True)
def _hartley_apply(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """Hartley-normalised (n, 2) points and the similarity T of `_hartley`."""
    cx, cy, sc = _hartley(p)
    t = np.zeros((3, 3))
    t[0, 0] = sc
    t[1, 1] = sc
    t[0, 2] = -sc * cx
    t[1, 2] = -sc * cy
    t[2, 2] = 1.0
    pn = np.empty((p.shape[0], 2))
    for i in range(p.shape[0]):
        pn[i, 0] = (p[i, 0] - cx) * sc
        pn[i, 1] = (p[i, 1] - cy) * sc
    return pn, t


@numba.njit(cache=True)
def hartley_pair(
    src: np.ndarray, dst: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """Compiled `motion_models.hartley_normalized` of one (N, 2) pair: sn, dn, ts, td."""
    sn, ts = _hartley_apply(src)
    dn, td = _hartley_apply(dst)
    return sn, dn, ts, td


@numba.njit(cache=True)
def _null_vector(a: np.ndarray, out: np.ndarray, tol: float) -> bool:  # pragma: no cover
    """Null vector of an (r, r + 1) matrix by Gaussian elimination with full pivoting.

    `a` is overwritten. Returns False when the rank is below r (relative pivot < tol).
    """
    r = a.shape[0]
    c = a.shape[1]
    perm = np.arange(c)
    scale = 0.0
    for i in range(r):
        for j in range(c):
            scale = max(scale, abs(a[i, j]))
    if scale == 0.0:
        return False
    for k in range(r):
        # full pivot search in the remaining block
        pi, pj, best = k, k, 0.0
        for i in range(k, r):
            for j in range(k, c):
                v = abs(a[i, j])
                if v > best:
                    best, pi, pj = v, i, j
        if best <= tol * scale:
            return False
        if pi != k:
            for j in range(c):
                a[k, j], a[pi, j] = a[pi, j], a[k, j]
        if pj != k:
            for i in range(r):
                a[i, k], a[i, pj] = a[i, pj], a[i, k]
            perm[k], perm[pj] = perm[pj], perm[k]
        for i in range(k + 1, r):
            f = a[i, k] / a[k, k]
            if f != 0.0:
                for j in range(k, c):
                    a[i, j] -= f * a[k, j]
    # back substitution with the free (last) variable set to 1
    x = np.zeros(c)
    x[c - 1] = 1.0
    for k in range(r - 1, -1, -1):
        acc = 0.0
        for j in range(k + 1, c):
            acc += a[k, j] * x[j]
        x[k] = -acc / a[k, k]
    norm = 0.0
    for j in range(c):
        norm += x[j] * x[j]
    norm = np.sqrt(norm)
    for j in range(c):
        out[perm[j]] = x[j] / norm
    return True


@numba.njit(cache=True)
def homography_minimal(
    src: np.ndarray, dst: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """Normalized 4-point DLT of (B, 4, 2) samples -> (B, 3, 3) matrices and a (B,) valid mask."""
    b = src.shape[0]
    mats = np.zeros((b, 3, 3))
    ok = np.zeros(b, dtype=np.bool_)
    a = np.empty((8, 9))
    h = np.empty(9)
    for k in range(b):
        sx, sy, ss = _hartley(src[k])
        dx, dy, ds = _hartley(dst[k])
        for i in range(4):
            x = (src[k, i, 0] - sx) * ss
            y = (src[k, i, 1] - sy) * ss
            u = (dst[k, i, 0] - dx) * ds
            v = (dst[k, i, 1] - dy) * ds
            a[2 * i, 0] = -x
            a[2 * i, 1] = -y
            a[2 * i, 2] = -1.0
            a[2 * i, 3] = 0.0
            a[2 * i, 4] = 0.0
            a[2 * i, 5] = 0.0
            a[2 * i, 6] = u * x
            a[2 * i, 7] = u * y
            a[2 * i, 8] = u
            a[2 * i + 1, 0] = 0.0
            a[2 * i + 1, 1] = 0.0
            a[2 * i + 1, 2] = 0.0
            a[2 * i + 1, 3] = -x
            a[2 * i + 1, 4] = -y
            a[2 * i + 1, 5] = -1.0
            a[2 * i + 1, 6] = v * x
            a[2 * i + 1, 7] = v * y
            a[2 * i + 1, 8] = v
        if not _null_vector(a, h, 1e-10):
            continue
        # H = Td^-1 Hn Ts with Ts = [[s, 0, -s cx], [0, s, -s cy], [0, 0, 1]]
        hn = h.reshape(3, 3)
        m = np.empty((3, 3))
        for i in range(3):
            m[i, 0] = hn[i, 0] * ss
            m[i, 1] = hn[i, 1] * ss
            m[i, 2] = hn[i, 2] - ss * (hn[i, 0] * sx + hn[i, 1] * sy)
        for j in range(3):
            m0 = m[0, j] / ds + dx * m[2, j]
            m1 = m[1, j] / ds + dy * m[2, j]
            m[0, j] = m0
            m[1, j] = m1
        if m[2, 2] == 0.0 or not np.isfinite(m).all():
            continue
        for i in range(3):
            for j in range(3):
                mats[k, i, j] = m[i, j] / m[2, 2]
        ok[k] = True
    return mats, ok


@numba.njit(cache=True)
def _dlt_normal_matrix(
    m0: np.ndarray, mu: np.ndarray, mv: np.ndarray, mw: np.ndarray
) -> np.ndarray:  # pragma: no cover
    """The symmetric 9x9 matrix of a homography's DLT rows from its 3x3 moment blocks.

    With p = (x, y, 1) and the target (u, v), the rows of point i are
    (p, 0, -u p) and (0, p, -v p); their normal matrix is made of the upper
    triangles of the moments m0 = sum p p^T, mu = sum u p p^T, mv = sum v p p^T and
    mw = sum (u^2 + v^2) p p^T (weighted sums give the Gauss-Newton J^T J).
    """
    out = np.zeros((9, 9))
    for a in range(3):
        for b in range(a, 3):
            out[a, b] = m0[a, b]
            out[3 + a, 3 + b] = m0[a, b]
            out[a, 6 + b] = -mu[a, b]
            out[b, 6 + a] = -mu[a, b]
            out[3 + a, 6 + b] = -mv[a, b]
            out[3 + b, 6 + a] = -mv[a, b]
            out[6 + a, 6 + b] = mw[a, b]
    for a in range(9):
        for b in range(a):
            out[a, b] = out[b, a]
    return out


@numba.njit(cache=True)
def dlt_fit(
    sn: np.ndarray, dn: np.ndarray, idx: np.ndarray, ts: np.ndarray, td_inv: np.ndarray
) -> tuple[np.ndarray, bool]:  # pragma: no cover
    """Normalised DLT homography of the points `idx` of (sn, dn) -> (3, 3) matrix, ok.

    ``A^T A`` of the DLT rows ``(-p, 0, u p)`` and ``(0, -p, v p)`` (p = (x, y, 1)) is
    made of the moments ``sum p p^T`` weighted by 1, u, v and ``u^2 + v^2``; its
    eigenvector of the smallest eigenvalue, denormalised as ``td_inv H ts``, is the
    estimate. Not ok when the second smallest eigenvalue vanishes (degenerate subset)
    or the matrix is not finite.
    """
    m0 = np.zeros((3, 3))
    mu = np.zeros((3, 3))
    mv = np.zeros((3, 3))
    mw = np.zeros((3, 3))
    p = np.empty(3)
    p[2] = 1.0
    for i in idx:
        p[0] = sn[i, 0]
        p[1] = sn[i, 1]
        u = dn[i, 0]
        v = dn[i, 1]
        uv2 = u * u + v * v
        for a in range(3):
            for b in range(a, 3):
                pp = p[a] * p[b]
                m0[a, b] += pp
                mu[a, b] += u * pp
                mv[a, b] += v * pp
                mw[a, b] += uv2 * pp
    ata = _dlt_normal_matrix(m0, mu, mv, mw)
    evals, evecs = np.linalg.eigh(ata)
    out = np.zeros((3, 3))
    if evals[1] <= 1e-16 * max(evals[8], 1e-300):
        return out, False
    hn = np.ascontiguousarray(evecs[:, 0]).reshape(3, 3)
    out = td_inv @ hn @ ts
    return out, bool(np.isfinite(out).all())


@numba.njit(cache=True)
def null_vectors(a: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """Unit null vectors of (B, r, r + 1) matrices -> (B, r + 1) and a (B,) full-rank mask."""
    b = a.shape[0]
    out = np.zeros((b, a.shape[2]))
    ok = np.zeros(b, dtype=np.bool_)
    work = np.empty((a.shape[1], a.shape[2]))
    h = np.empty(a.shape[2])
    for k in range(b):
        work[:, :] = a[k]
        if _null_vector(work, h, tol):
            out[k] = h
            ok[k] = True
    return out, ok


@numba.njit(cache=True)
def dlt_fit_batch(
    sn: np.ndarray, dn: np.ndarray, idx: np.ndarray, ts: np.ndarray, td_inv: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """`dlt_fit` of each row of a (B, k) index array -> (B, 3, 3) matrices, (B,) ok."""
    b = idx.shape[0]
    mats = np.zeros((b, 3, 3))
    ok = np.zeros(b, dtype=np.bool_)
    for j in range(b):
        mats[j], ok[j] = dlt_fit(sn, dn, idx[j], ts, td_inv)
    return mats, ok


@numba.njit(cache=True)
def eight_point_fit(
    sn: np.ndarray, dn: np.ndarray, idx: np.ndarray, t0: np.ndarray, t1: np.ndarray
) -> tuple[np.ndarray, bool]:  # pragma: no cover
    """Normalised eight-point F of the points `idx` of (sn, dn) -> (3, 3) matrix, ok.

    The eigenvector of the smallest eigenvalue of ``A^T A`` (rows kron(x1, x0)),
    made rank 2 by zeroing its smallest singular value, denormalised as
    ``t1^T F t0``. Not ok when the second smallest eigenvalue vanishes or F is zero
    or not finite.
    """
    ata = np.zeros((9, 9))
    r = np.empty(9)
    for i in idx:
        x0 = sn[i, 0]
        y0 = sn[i, 1]
        x1 = dn[i, 0]
        y1 = dn[i, 1]
        r[0] = x1 * x0
        r[1] = x1 * y0
        r[2] = x1
        r[3] = y1 * x0
        r[4] = y1 * y0
        r[5] = y1
        r[6] = x0
        r[7] = y0
        r[8] = 1.0
        for p in range(9):
            for q in range(p, 9):
                ata[p, q] += r[p] * r[q]
    for p in range(9):
        for q in range(p):
            ata[p, q] = ata[q, p]
    evals, evecs = np.linalg.eigh(ata)
    out = np.zeros((3, 3))
    if evals[1] <= 1e-18 * max(evals[8], 1e-300):
        return out, False
    fn = np.ascontiguousarray(evecs[:, 0]).reshape(3, 3)
    u, sv, vt = np.linalg.svd(fn)
    for j in range(3):
        u[:, j] *= sv[j] if j < 2 else 0.0
    out = t1.T @ (u @ vt) @ t0
    norm = np.sqrt((out * out).sum())
    return out, bool(np.isfinite(out).all() and norm > 0.0)


@numba.njit(cache=True)
def eight_point_fit_batch(
    sn: np.ndarray, dn: np.ndarray, idx: np.ndarray, t0: np.ndarray, t1: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """`eight_point_fit` of each row of a (B, k) index array -> (B, 3, 3), (B,) ok."""
    b = idx.shape[0]
    mats = np.zeros((b, 3, 3))
    ok = np.zeros(b, dtype=np.bool_)
    for j in range(b):
        mats[j], ok[j] = eight_point_fit(sn, dn, idx[j], t0, t1)
    return mats, ok


@numba.njit(cache=True)
def orientation_ok(src: np.ndarray, dst: np.ndarray) -> np.ndarray:  # pragma: no cover
    """`HomographyModel.sample_ok` of (B, 4, 2) samples: no collinear triple, one orientation."""
    b = src.shape[0]
    ok = np.zeros(b, dtype=np.bool_)
    for k in range(b):
        sign = 0.0
        good = True
        for t in range(4):
            i, j, m = _TRIPLES[t, 0], _TRIPLES[t, 1], _TRIPLES[t, 2]
            os_ = (src[k, j, 0] - src[k, i, 0]) * (src[k, m, 1] - src[k, i, 1]) - (
                src[k, j, 1] - src[k, i, 1]
            ) * (src[k, m, 0] - src[k, i, 0])
            od = (dst[k, j, 0] - dst[k, i, 0]) * (dst[k, m, 1] - dst[k, i, 1]) - (
                dst[k, j, 1] - dst[k, i, 1]
            ) * (dst[k, m, 0] - dst[k, i, 0])
            if os_ == 0.0 or od == 0.0:
                good = False
                break
            s = np.sign(os_) * np.sign(od)
            if t == 0:
                sign = s
            elif s != sign:
                good = False
                break
        ok[k] = good
    return ok


@numba.njit(cache=True)
def pair_moments(
    src: np.ndarray, dst: np.ndarray, select: np.ndarray
) -> np.ndarray:  # pragma: no cover
    """Moments of selected correspondences: n, sums of x, y, u, v, xx, xy, yy, xu, xv, yu, yv."""
    out = np.zeros(12)
    for i in range(src.shape[0]):
        if not select[i]:
            continue
        x = src[i, 0]
        y = src[i, 1]
        u = dst[i, 0]
        v = dst[i, 1]
        out[0] += 1.0
        out[1] += x
        out[2] += y
        out[3] += u
        out[4] += v
        out[5] += x * x
        out[6] += x * y
        out[7] += y * y
        out[8] += x * u
        out[9] += x * v
        out[10] += y * u
        out[11] += y * v
    return out


@numba.njit(cache=True)
def homography_lm_system(
    h: np.ndarray, sn: np.ndarray, dn: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:  # pragma: no cover
    """Gauss-Newton system of the weighted transfer error of a homography (9-vector `h`).

    For ``p = (h1 x + h2 y + h3, h4 x + h5 y + h6) / q`` with ``q = h7 x + h8 y + h9``
    and residual ``r = p - d``: returns ``J^T W J`` (9 x 9), ``J^T W r`` (9) and the
    cost ``sum w |r|^2`` (inf when a point maps to infinity), the quantities of
    `HomographyModel.refine_trusted` in one pass.
    """
    # J rows: ju = (p, 0, -pu p) / q, jv = (0, p, -pv p) / q with p = (x, y, 1), so
    # J^T W J is made of four weighted moments of p p^T (3 x 3 blocks) and J^T W r of
    # three weighted sums of p: about a third of the products of the dense rows.
    m0 = np.zeros((3, 3))
    mu = np.zeros((3, 3))
    mv = np.zeros((3, 3))
    mw = np.zeros((3, 3))
    g = np.zeros(9)
    p = np.empty(3)
    p[2] = 1.0
    cost = 0.0
    for i in range(sn.shape[0]):
        x = sn[i, 0]
        y = sn[i, 1]
        u = h[0] * x + h[1] * y + h[2]
        v = h[3] * x + h[4] * y + h[5]
        q = h[6] * x + h[7] * y + h[8]
        if abs(q) < 1e-12:
            return np.zeros((9, 9)), g, np.inf
        iq = 1.0 / q
        pu = u * iq
        pv = v * iq
        ru = pu - dn[i, 0]
        rv = pv - dn[i, 1]
        wi = w[i]
        cost += wi * (ru * ru + rv * rv)
        c = wi * iq * iq
        cu = c * pu
        cv = c * pv
        cw = c * (pu * pu + pv * pv)
        gu = wi * iq * ru
        gv = wi * iq * rv
        gw = -wi * iq * (pu * ru + pv * rv)
        p[0] = x
        p[1] = y
        for a in range(3):
            g[a] += gu * p[a]
            g[3 + a] += gv * p[a]
            g[6 + a] += gw * p[a]
            for b in range(a, 3):
                pp = p[a] * p[b]
                m0[a, b] += c * pp
                mu[a, b] += cu * pp
                mv[a, b] += cv * pp
                mw[a, b] += cw * pp
    jtj = _dlt_normal_matrix(m0, mu, mv, mw)
    return jtj, g, cost


@numba.njit(cache=True)
def homography_transfer_cost(
    h: np.ndarray, sn: np.ndarray, dn: np.ndarray, w: np.ndarray
) -> float:  # pragma: no cover
    """``sum w |p - d|^2`` of `homography_lm_system` alone (inf at infinity)."""
    cost = 0.0
    for i in range(sn.shape[0]):
        x = sn[i, 0]
        y = sn[i, 1]
        q = h[6] * x + h[7] * y + h[8]
        if abs(q) < 1e-12:
            return np.inf
        ru = (h[0] * x + h[1] * y + h[2]) / q - dn[i, 0]
        rv = (h[3] * x + h[4] * y + h[5]) / q - dn[i, 1]
        cost += w[i] * (ru * ru + rv * rv)
    return cost


@numba.njit(cache=True)
def homography_lm(
    h: np.ndarray, sn: np.ndarray, dn: np.ndarray, w: np.ndarray, num_iter: int, tolerance: float
) -> np.ndarray:  # pragma: no cover
    """Levenberg-Marquardt on the weighted transfer error from the unit 9-vector `h`.

    Each iteration builds `homography_lm_system`, tries damped steps
    ``(J^T W J + lam diag(J^T W J)) step = -J^T W r`` (lam x 10 on failure, / 10 on
    success, at most 10 tries) and stops when a step improves the cost by less than
    `tolerance` relative, or none does. Returns the refined unit vector.
    """
    h = h.copy()
    lam = 1e-3
    a = np.empty((9, 9))
    for _ in range(num_iter):
        jtj, g, current = homography_lm_system(h, sn, dn, w)
        if not np.isfinite(current):
            break
        improved = False
        for _ in range(10):
            a[:, :] = jtj
            for i in range(9):
                a[i, i] += lam * (jtj[i, i] + 1e-12)
            cand = h - np.linalg.solve(a, g)
            cand /= np.sqrt((cand * cand).sum())
            c = homography_transfer_cost(cand, sn, dn, w)
            if c < current:
                h = cand
                lam = max(lam / 10.0, 1e-12)
                improved = current - c > tolerance * max(current, 1e-300)
                break
            lam *= 10.0
        if not improved:
            break
    return h
