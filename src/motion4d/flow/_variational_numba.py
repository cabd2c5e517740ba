"""Numba kernels of the robust variational flow solver (private).

Each kernel has a slow, readable reference in the tests (tests/flow/test_variational.py)
that it is checked against. Callers pass contiguous float32 arrays of matching shapes.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, fastmath=True, inline="always")
def _rof_primal(image, px, py, th, g):  # pragma: no cover - numba
    """Write the primal ``g = image + theta * div p`` (negative adjoint of forward differences).

    The first row and column are handled apart so that the inner loops have no branch.
    """
    h, w = image.shape
    for y in prange(h):
        up = py[y - 1, 0] if y > 0 else np.float32(0.0)
        g[y, 0] = image[y, 0] + th * (px[y, 0] + py[y, 0] - up)
        if y > 0:
            for x in range(1, w):
                d = px[y, x] - px[y, x - 1] + py[y, x] - py[y - 1, x]
                g[y, x] = image[y, x] + th * d
        else:
            for x in range(1, w):
                g[y, x] = image[y, x] + th * (px[y, x] - px[y, x - 1] + py[y, x])


@njit(cache=True, fastmath=True, parallel=True)
def _rof_dual(image: np.ndarray, theta: float, num_iter: int) -> np.ndarray:
    """Structure part of `image` by ROF denoising, projected dual gradient (Chambolle 2004).

    Minimises ``TV(s) + |s - image|^2 / (2 theta)`` through its dual:
    ``s = image + theta * div p`` with ``|p| <= 1``, step ``1 / (4 theta)``,
    forward differences for the gradient and their negative adjoint for the divergence.
    The last column of ``p_x`` and the last row of ``p_y`` stay 0 (Neumann boundary);
    the loops treat them apart so that the inner loops have no branch.
    """
    h, w = image.shape
    px = np.zeros((h, w), np.float32)
    py = np.zeros((h, w), np.float32)
    g = np.empty((h, w), np.float32)
    step = np.float32(1.0 / (4.0 * theta))
    th = np.float32(theta)
    one = np.float32(1.0)
    for _ in range(num_iter):
        _rof_primal(image, px, py, th, g)
        for y in prange(h):
            if y < h - 1:
                for x in range(w - 1):
                    qx = px[y, x] + step * (g[y, x + 1] - g[y, x])
                    qy = py[y, x] + step * (g[y + 1, x] - g[y, x])
                    n = max(one, np.sqrt(qx * qx + qy * qy))
                    px[y, x] = qx / n
                    py[y, x] = qy / n
                qy = py[y, w - 1] + step * (g[y + 1, w - 1] - g[y, w - 1])
                py[y, w - 1] = qy / max(one, abs(qy))
            else:
                for x in range(w - 1):
                    qx = px[y, x] + step * (g[y, x + 1] - g[y, x])
                    px[y, x] = qx / max(one, abs(qx))
    _rof_primal(image, px, py, th, g)
    return g


@njit(cache=True, fastmath=True, error_model="numpy")
def _penalty_weight(r2: float, alpha: float, epsilon2: float, exponent: float) -> float:
    """IRLS weight rho'(x) / x of the GNC-blended penalty at ``x^2 = r2``.

    ``rho = alpha * x^2 + (1 - alpha) * (x^2 + epsilon^2)^exponent``.
    """
    if alpha >= 1.0:
        return np.float32(2.0)
    wr = np.float32(2.0) * exponent * (r2 + epsilon2) ** (exponent - np.float32(1.0))
    return alpha * np.float32(2.0) + (np.float32(1.0) - alpha) * wr


@njit(cache=True, fastmath=True, inline="always")
def _sor_row(y, s, w, cf, eo, uo, vo, ui, vi, om):
    """One over-relaxed block Gauss-Seidel update of the pixels ``x = s + 2 i`` of row `y`.

    Colour-compacted layout (see `_irls_sor`): the pixels of one colour are contiguous,
    so the loop vectorises. `cf` holds this colour's channels (c1, c2, m11, m12, m22 and
    the weights of the edges to the right, eu, ev, and below, su, sv), `eo` the other
    colour's; `uo`, `vo` the other colour's flow, `ui`, `vi` this colour's (updated).
    The left / right neighbours of compacted pixel i are the other colour's
    ``i + s - 1`` and ``i + s`` in the same row, the upper / lower ones its ``i`` in the
    rows above and below.
    """
    yp = y + 1
    for i in range(1, (w - s + 1) // 2 + 1):
        lf = i + s - 1
        rt = i + s
        b1 = (
            cf[0, yp, i]
            + eo[5, yp, lf] * uo[yp, lf]
            + cf[5, yp, i] * uo[yp, rt]
            + eo[7, yp - 1, i] * uo[yp - 1, i]
            + cf[7, yp, i] * uo[yp + 1, i]
        )
        b2 = (
            cf[1, yp, i]
            + eo[6, yp, lf] * vo[yp, lf]
            + cf[6, yp, i] * vo[yp, rt]
            + eo[8, yp - 1, i] * vo[yp - 1, i]
            + cf[8, yp, i] * vo[yp + 1, i]
        )
        nu = cf[2, yp, i] * b1 + cf[3, yp, i] * b2
        nv = cf[3, yp, i] * b1 + cf[4, yp, i] * b2
        ui[yp, i] += om * (nu - ui[yp, i])
        vi[yp, i] += om * (nv - vi[yp, i])


@njit(cache=True, fastmath=True, inline="always")
def _colour_copy(full, red, black, to_colours):  # pragma: no cover - numba
    """Copy a (h, w) array into its colour-compacted halves or back (`to_colours` False).

    Pixel (y, x) of colour ``(x + y) % 2`` (0 red, 1 black) is ``[y + 1, x // 2 + 1]`` of
    its half (one pixel of zero padding all round).
    """
    h, w = full.shape
    for y in prange(h):
        for colour in range(2):
            half = red if colour == 0 else black
            s = (y + colour) % 2
            for i in range(1, (w - s + 1) // 2 + 1):
                if to_colours:
                    half[y + 1, i] = full[y, s + 2 * i - 2]
                else:
                    full[y, s + 2 * i - 2] = half[y + 1, i]


@njit(cache=True, fastmath=True, parallel=True, error_model="numpy")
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

    Every array is colour-compacted: pixel (y, x) of colour ``(x + y) % 2`` (0 red,
    1 black) sits at ``[y + 1, x // 2 + 1]`` of its colour's arrays (zero padded), so
    that a sweep reads contiguous memory (`_sor_row`).
    """
    h, w = ix.shape
    eps2 = np.float32(epsilon * epsilon)
    lam32 = np.float32(lam)
    al = np.float32(alpha)
    ex = np.float32(exponent)
    om = np.float32(omega)
    # per colour, zero padded: channels c1, c2, m11, m12, m22 and the weights of the
    # pixel's edges to the right (eu, ev) and below (su, sv); the total flow (U, V)
    half_w = (w + 1) // 2 + 2
    red = np.zeros((9, h + 2, half_w), np.float32)
    black = np.zeros((9, h + 2, half_w), np.float32)
    u_red = np.zeros((h + 2, half_w), np.float32)
    v_red = np.zeros((h + 2, half_w), np.float32)
    u_black = np.zeros((h + 2, half_w), np.float32)
    v_black = np.zeros((h + 2, half_w), np.float32)
    matched = mw.shape[0] == h and mw.shape[1] == w
    meps2 = np.float32(match_epsilon * match_epsilon)
    _colour_copy(u0 + du, u_red, u_black, True)
    _colour_copy(v0 + dv, v_red, v_black, True)
    for _ in range(num_linear):
        for y in prange(h):
            for colour in range(2):
                cf = red if colour == 0 else black
                ui = u_red if colour == 0 else u_black
                vi = v_red if colour == 0 else v_black
                uo = u_black if colour == 0 else u_red
                vo = v_black if colour == 0 else v_red
                s = (y + colour) % 2
                # edges to the right (all pixels but one in the last column)
                for i in range(1, (w - s) // 2 + 1):
                    a = uo[y + 1, i + s] - ui[y + 1, i]
                    b = vo[y + 1, i + s] - vi[y + 1, i]
                    cf[5, y + 1, i] = lam32 * _penalty_weight(a * a, al, eps2, ex)
                    cf[6, y + 1, i] = lam32 * _penalty_weight(b * b, al, eps2, ex)
                if y < h - 1:  # edges below
                    for i in range(1, (w - s + 1) // 2 + 1):
                        a = uo[y + 2, i] - ui[y + 1, i]
                        b = vo[y + 2, i] - vi[y + 1, i]
                        cf[7, y + 1, i] = lam32 * _penalty_weight(a * a, al, eps2, ex)
                        cf[8, y + 1, i] = lam32 * _penalty_weight(b * b, al, eps2, ex)
        for y in prange(h):
            for colour in range(2):
                cf = red if colour == 0 else black
                eo = black if colour == 0 else red
                ui = u_red if colour == 0 else u_black
                vi = v_red if colour == 0 else v_black
                s = (y + colour) % 2
                for i in range(1, (w - s + 1) // 2 + 1):
                    x = s + 2 * i - 2
                    uc = ui[y + 1, i]
                    vc = vi[y + 1, i]
                    gx = ix[y, x]
                    gy = iy[y, x]
                    itp = it[y, x] - gx * u0[y, x] - gy * v0[y, x]
                    r = itp + gx * uc + gy * vc
                    wdp = _penalty_weight(r * r, al, eps2, ex)
                    # edges left / above belong to the neighbours (the other colour)
                    su = eo[5, y + 1, i + s - 1] + cf[5, y + 1, i] + eo[7, y, i] + cf[7, y + 1, i]
                    sv = eo[6, y + 1, i + s - 1] + cf[6, y + 1, i] + eo[8, y, i] + cf[8, y + 1, i]
                    a11 = wdp * gx * gx + su
                    a12 = wdp * gx * gy
                    a22 = wdp * gy * gy + sv
                    c1 = -wdp * gx * itp
                    c2 = -wdp * gy * itp
                    if matched and mw[y, x] > 0:
                        eu_ = uc - mu[y, x]
                        ev_ = vc - mv[y, x]
                        wm = mw[y, x] / np.sqrt(eu_ * eu_ + ev_ * ev_ + meps2)
                        a11 += wm
                        a22 += wm
                        c1 += wm * mu[y, x]
                        c2 += wm * mv[y, x]
                    det = a11 * a22 - a12 * a12
                    if det > 1e-20:
                        inv = np.float32(1.0) / det
                    else:
                        inv = np.float32(0.0)
                    cf[0, y + 1, i] = c1
                    cf[1, y + 1, i] = c2
                    cf[2, y + 1, i] = a22 * inv
                    cf[3, y + 1, i] = -a12 * inv
                    cf[4, y + 1, i] = a11 * inv
        for _ in range(num_sor):
            # a full red sweep ((x + y) even), then a full black sweep; the rows of one
            # colour are independent, so each sweep runs in parallel over rows
            for y in prange(h):
                _sor_row(y, y % 2, w, red, black, u_black, v_black, u_red, v_red, om)
            for y in prange(h):
                _sor_row(y, (y + 1) % 2, w, black, red, u_red, v_red, u_black, v_black, om)
    _colour_copy(du, u_red, u_black, False)
    _colour_copy(dv, v_red, v_black, False)
    du -= u0
    dv -= v0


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
