"""Numba kernels of the robust variational flow solver (private).

Each kernel has a slow, readable reference in the tests (tests/flow/test_variational.py)
that it is checked against. Callers pass contiguous float32 arrays of matching shapes.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, fastmath=True, inline="always")
def _rof_primal(image, px, py, th, g):  # pragma: no cover - numba
    """Write the primal ``g = image + theta * div p`` (negative adjoint of forward differences)."""
    h, w = image.shape
    for y in prange(h):
        for x in range(w):
            d = px[y, x] + py[y, x]
            if x > 0:
                d -= px[y, x - 1]
            if y > 0:
                d -= py[y - 1, x]
            g[y, x] = image[y, x] + th * d


@njit(cache=True, fastmath=True, parallel=True)
def _rof_dual(image: np.ndarray, theta: float, num_iter: int) -> np.ndarray:
    """Structure part of `image` by ROF denoising, projected dual gradient (Chambolle 2004).

    Minimises ``TV(s) + |s - image|^2 / (2 theta)`` through its dual:
    ``s = image + theta * div p`` with ``|p| <= 1``, step ``1 / (4 theta)``,
    forward differences for the gradient and their negative adjoint for the divergence.
    """
    h, w = image.shape
    px = np.zeros((h, w), np.float32)
    py = np.zeros((h, w), np.float32)
    g = np.empty((h, w), np.float32)
    step = np.float32(1.0 / (4.0 * theta))
    th = np.float32(theta)
    for _ in range(num_iter):
        _rof_primal(image, px, py, th, g)
        for y in prange(h):
            for x in range(w):
                gx = g[y, x + 1] - g[y, x] if x < w - 1 else np.float32(0.0)
                gy = g[y + 1, x] - g[y, x] if y < h - 1 else np.float32(0.0)
                qx = px[y, x] + step * gx
                qy = py[y, x] + step * gy
                n = np.sqrt(qx * qx + qy * qy)
                if n > 1.0:
                    qx /= n
                    qy /= n
                # the last column / row of p stays 0 (Neumann boundary)
                px[y, x] = qx if x < w - 1 else np.float32(0.0)
                py[y, x] = qy if y < h - 1 else np.float32(0.0)
    _rof_primal(image, px, py, th, g)
    return g


@njit(cache=True, fastmath=True)
def _penalty_weight(r2: float, alpha: float, epsilon2: float, exponent: float) -> float:
    """IRLS weight rho'(x) / x of the GNC-blended penalty at ``x^2 = r2``.

    ``rho = alpha * x^2 + (1 - alpha) * (x^2 + epsilon^2)^exponent``.
    """
    if alpha >= 1.0:
        return np.float32(2.0)
    wr = np.float32(2.0) * exponent * (r2 + epsilon2) ** (exponent - np.float32(1.0))
    return alpha * np.float32(2.0) + (np.float32(1.0) - alpha) * wr


@njit(cache=True, fastmath=True, inline="always")
def _sor_row(y, start, w, c1, c2, m11, m12, m22, eu, ev, su_, sv_, uu, vv, om):
    """One over-relaxed block Gauss-Seidel update of every other pixel of row `y`."""
    yp = y + 1
    for x in range(start, w, 2):
        xp = x + 1
        b1 = (
            c1[y, x]
            + eu[yp, xp - 1] * uu[yp, xp - 1]
            + eu[yp, xp] * uu[yp, xp + 1]
            + su_[yp - 1, xp] * uu[yp - 1, xp]
            + su_[yp, xp] * uu[yp + 1, xp]
        )
        b2 = (
            c2[y, x]
            + ev[yp, xp - 1] * vv[yp, xp - 1]
            + ev[yp, xp] * vv[yp, xp + 1]
            + sv_[yp - 1, xp] * vv[yp - 1, xp]
            + sv_[yp, xp] * vv[yp + 1, xp]
        )
        nu = m11[y, x] * b1 + m12[y, x] * b2
        nv = m12[y, x] * b1 + m22[y, x] * b2
        uu[yp, xp] += om * (nu - uu[yp, xp])
        vv[yp, xp] += om * (nv - vv[yp, xp])


@njit(cache=True, fastmath=True, parallel=True)
def _irls_sor(
    ix: np.ndarray,
    iy: np.ndarray,
    it: np.ndarray,
    u0: np.ndarray,
    v0: np.ndarray,
    du: np.ndarray,
    dv: np.ndarray,
    lam: float,
    alpha: float,
    epsilon: float,
    exponent: float,
    num_linear: int,
    num_sor: int,
    omega: float,
    mu: np.ndarray,
    mv: np.ndarray,
    mw: np.ndarray,
    match_epsilon: float,
) -> None:
    """Solve for the flow increment (du, dv) in place by IRLS + red-black block SOR.

    Energy (linearised brightness constancy around the flow (u0, v0)):
    ``sum_p rho(It + Ix du + Iy dv) + lam * sum_edges rho(grad(u0 + du)) + rho(grad(v0 + dv))``
    over the 4-connected first differences. Each of `num_linear` outer passes freezes the
    IRLS weights ``rho'(x)/x`` at the current estimate and runs `num_sor` red-black sweeps
    of pixel-block (2 x 2) successive over-relaxation on the normal equations, written for
    the total flow ``U = u0 + du``:
    ``(wd Ix^2 + sum_q c_q) U_p + wd Ix Iy V_p = -wd Ix (It - Ix u0 - Iy v0) + sum_q c_q U_q``.

    The matching term of Brox and Malik (LDOF), ``sum_p mw_p psi(e_p^2)`` with
    ``e = |(U, V) - (mu, mv)|`` and the Charbonnier ``psi(e^2) = sqrt(e^2 + eps^2)``
    (``eps = match_epsilon``), adds the IRLS weight ``wm = mw / sqrt(e^2 + eps^2)`` to both
    diagonal entries and ``wm (mu, mv)`` to the right-hand side; `mw` of shape (1, 1)
    disables it.
    """
    h, w = ix.shape
    eps2 = np.float32(epsilon * epsilon)
    lam32 = np.float32(lam)
    al = np.float32(alpha)
    ex = np.float32(exponent)
    om = np.float32(omega)
    # total flow, padded by one pixel; edge weights padded with zeros at the border
    uu = np.zeros((h + 2, w + 2), np.float32)
    vv = np.zeros((h + 2, w + 2), np.float32)
    eu = np.zeros((h + 2, w + 2), np.float32)  # edge (y, x) - (y, x + 1), padded coords
    ev = np.zeros((h + 2, w + 2), np.float32)
    su_ = np.zeros((h + 2, w + 2), np.float32)  # edge (y, x) - (y + 1, x), padded coords
    sv_ = np.zeros((h + 2, w + 2), np.float32)
    m11 = np.empty((h, w), np.float32)
    m12 = np.empty((h, w), np.float32)
    m22 = np.empty((h, w), np.float32)
    c1 = np.empty((h, w), np.float32)
    c2 = np.empty((h, w), np.float32)
    matched = mw.shape[0] == h and mw.shape[1] == w
    meps2 = np.float32(match_epsilon * match_epsilon)
    for y in range(h):
        for x in range(w):
            uu[y + 1, x + 1] = u0[y, x] + du[y, x]
            vv[y + 1, x + 1] = v0[y, x] + dv[y, x]
    for _ in range(num_linear):
        for y in prange(h):
            for x in range(w):
                uc = uu[y + 1, x + 1]
                vc = vv[y + 1, x + 1]
                if x < w - 1:
                    a = uu[y + 1, x + 2] - uc
                    b = vv[y + 1, x + 2] - vc
                    eu[y + 1, x + 1] = lam32 * _penalty_weight(a * a, al, eps2, ex)
                    ev[y + 1, x + 1] = lam32 * _penalty_weight(b * b, al, eps2, ex)
                if y < h - 1:
                    a = uu[y + 2, x + 1] - uc
                    b = vv[y + 2, x + 1] - vc
                    su_[y + 1, x + 1] = lam32 * _penalty_weight(a * a, al, eps2, ex)
                    sv_[y + 1, x + 1] = lam32 * _penalty_weight(b * b, al, eps2, ex)
        for y in prange(h):
            for x in range(w):
                gx = ix[y, x]
                gy = iy[y, x]
                itp = it[y, x] - gx * u0[y, x] - gy * v0[y, x]
                r = itp + gx * uu[y + 1, x + 1] + gy * vv[y + 1, x + 1]
                wdp = _penalty_weight(r * r, al, eps2, ex)
                su = eu[y + 1, x] + eu[y + 1, x + 1] + su_[y, x + 1] + su_[y + 1, x + 1]
                sv = ev[y + 1, x] + ev[y + 1, x + 1] + sv_[y, x + 1] + sv_[y + 1, x + 1]
                a11 = wdp * gx * gx + su
                a12 = wdp * gx * gy
                a22 = wdp * gy * gy + sv
                c1[y, x] = -wdp * gx * itp
                c2[y, x] = -wdp * gy * itp
                if matched and mw[y, x] > 0:
                    eu_ = uu[y + 1, x + 1] - mu[y, x]
                    ev_ = vv[y + 1, x + 1] - mv[y, x]
                    wm = mw[y, x] / np.sqrt(eu_ * eu_ + ev_ * ev_ + meps2)
                    a11 += wm
                    a22 += wm
                    c1[y, x] += wm * mu[y, x]
                    c2[y, x] += wm * mv[y, x]
                det = a11 * a22 - a12 * a12
                if det > 1e-20:
                    inv = np.float32(1.0) / det
                else:
                    inv = np.float32(0.0)
                m11[y, x] = a22 * inv
                m12[y, x] = -a12 * inv
                m22[y, x] = a11 * inv
        for _ in range(num_sor):
            # a full red sweep ((x + y) even), then a full black sweep; the rows of one
            # colour are independent, so each sweep runs in parallel over rows
            for y in prange(h):
                _sor_row(y, y % 2, w, c1, c2, m11, m12, m22, eu, ev, su_, sv_, uu, vv, om)
            for y in prange(h):
                _sor_row(y, (y + 1) % 2, w, c1, c2, m11, m12, m22, eu, ev, su_, sv_, uu, vv, om)
    for y in range(h):
        for x in range(w):
            du[y, x] = uu[y + 1, x + 1] - u0[y, x]
            dv[y, x] = vv[y + 1, x + 1] - v0[y, x]


_BISECTIONS = 16


@njit(cache=True, fastmath=True, inline="always")
def _weighted_count(vals: np.ndarray, wts: np.ndarray, n: int, t: float) -> float:
    """``sum(wts[:n][vals[:n] <= t])``, written as a product so that it vectorises."""
    s = np.float32(0.0)
    for j in range(n):
        s += wts[j] * np.float32(vals[j] <= t)
    return s


@njit(cache=True, fastmath=True, inline="always")
def _weighted_select(
    vals: np.ndarray, wts: np.ndarray, n: int, half: float, lo: float, hi: float
) -> float:
    """Smallest of ``vals[:n]`` (range [lo, hi]) whose cumulative weight reaches `half`.

    Bisection on the value: ``W(t) = sum(wts[vals <= t])`` is monotone, so the answer is
    the smallest value above the last ``t`` with ``W(t) < half``. Each step is a
    branch-free weighted count; `_BISECTIONS` halvings of the value range isolate the
    answer unless two values are closer than range / 2^_BISECTIONS (then the smaller of
    them is returned, an error below 2e-5 of the window's range).
    """
    if lo == hi:
        return lo
    h32 = np.float32(half)
    # invariant: W(lo') < half <= W(hi) with lo' just below lo
    if _weighted_count(vals, wts, n, lo) >= h32:
        return lo
    for _ in range(_BISECTIONS):
        mid = np.float32(0.5) * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        if _weighted_count(vals, wts, n, mid) >= h32:
            hi = mid
        else:
            lo = mid
    best = hi
    for j in range(n):
        v = vals[j]
        best = min(best, v if v > lo else best)
    return best


@njit(cache=True, fastmath=True, parallel=True)
def _weighted_median_flow(
    flow: np.ndarray,
    guide: np.ndarray,
    occlusion: np.ndarray,
    mask: np.ndarray,
    radius: int,
    sigma_spatial: float,
    sigma_intensity: float,
) -> np.ndarray:
    """Weighted median of each flow component over a (2 radius + 1)^2 window, at `mask`.

    Weight of neighbour j for pixel i:
    ``exp(-|i - j|^2 / (2 sigma_spatial^2) - (g_i - g_j)^2 / (2 sigma_intensity^2)) * o_j / o_i``
    (Sun, Roth and Black 2014, Eq. 8), the intensity factor tabulated at 1/4 grey-level
    steps. Pixels outside `mask` keep their input value. One pass over the window
    gathers the weights and both components with their ranges; each component's median
    is then found by `_weighted_select`. Rows run in parallel.
    """
    h, w, _ = flow.shape
    out = flow.copy()
    n = (2 * radius + 1) ** 2
    inv_s = 1.0 / (2.0 * sigma_spatial * sigma_spatial)
    inv_i = 1.0 / (2.0 * sigma_intensity * sigma_intensity)
    side = 2 * radius + 1
    spatial = np.empty((side, side), np.float32)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            spatial[dy + radius, dx + radius] = np.exp(-(dx * dx + dy * dy) * inv_s)
    # intensity weights tabulated at 1/4 grey-level steps
    levels = 4 * 256
    intensity = np.empty(levels + 1, np.float32)
    for j in range(levels + 1):
        dg = j / 4.0
        intensity[j] = np.exp(-dg * dg * inv_i)
    four = np.float32(4.0)
    half_step = np.float32(0.5)
    top = np.uint32(levels)
    for y in prange(h):
        wts = np.empty(n, np.float32)
        us = np.empty(n, np.float32)
        vs = np.empty(n, np.float32)
        for x in range(w):
            if not mask[y, x]:
                continue
            gi = guide[y, x]
            inv_oi = np.float32(1.0) / occlusion[y, x]
            k = 0
            total = np.float32(0.0)
            ulo = uhi = flow[y, x, 0]
            vlo = vhi = flow[y, x, 1]
            for yy in range(max(0, y - radius), min(h, y + radius + 1)):
                for xx in range(max(0, x - radius), min(w, x + radius + 1)):
                    # unsigned indices: no negative-index wraparound in the inner loop
                    j = min(np.uint32(abs(guide[yy, xx] - gi) * four + half_step), top)
                    wt = spatial[np.uint32(yy - y + radius), np.uint32(xx - x + radius)]
                    wt *= intensity[j]
                    wt *= occlusion[yy, xx] * inv_oi
                    wts[k] = wt
                    total += wt
                    a = flow[yy, xx, 0]
                    b = flow[yy, xx, 1]
                    us[k] = a
                    vs[k] = b
                    ulo = min(ulo, a)
                    uhi = max(uhi, a)
                    vlo = min(vlo, b)
                    vhi = max(vhi, b)
                    k += 1
            half = np.float32(0.5) * total
            out[y, x, 0] = _weighted_select(us, wts, k, half, ulo, uhi)
            out[y, x, 1] = _weighted_select(vs, wts, k, half, vlo, vhi)
    return out
