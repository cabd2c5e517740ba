"""Numba kernels of the KLT tracker: pyramidal translation LK and the affine consistency fit.

Images of a pyramid are packed in one flat float32 buffer; level ``L`` starts
at ``offsets[L]`` and has shape ``(heights[L], widths[L])``. The kernels run
serially without the GIL (`motion4d.track.klt` splits large feature sets over
threads) and trust their callers (`motion4d.track.klt`); readable references live in
`motion4d.track._klt_reference` and the tests compare both.
"""

from __future__ import annotations

import numba
import numpy as np

# fast math without the no-NaN / no-Inf assumptions (the kernels test finiteness)
_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

# status codes of a feature after one tracking step
TRACKED = 0
OUT_OF_BOUNDS = 1
SMALL_EIGENVALUE = 2
FORWARD_BACKWARD = 3
LARGE_DISSIMILARITY = 4
BAD_AFFINE = 5


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _sample(buf, off, h, w, x, y):  # pragma: no cover - compiled
    """Bilinear sample with the border replicated."""
    if x < 0.0:
        x = 0.0
    elif x > w - 1.0:
        x = w - 1.0
    if y < 0.0:
        y = 0.0
    elif y > h - 1.0:
        y = h - 1.0
    x0 = int(x)
    y0 = int(y)
    if x0 > w - 2:
        x0 = w - 2
    if y0 > h - 2:
        y0 = h - 2
    ax = x - x0
    ay = y - y0
    i = off + y0 * w + x0
    top = (1.0 - ax) * buf[i] + ax * buf[i + 1]
    bot = (1.0 - ax) * buf[i + w] + ax * buf[i + w + 1]
    return (1.0 - ay) * top + ay * bot


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _sample_inside(buf, w, x, y):  # pragma: no cover - compiled
    """Bilinear sample at a point known to lie inside [0, w - 2] x [0, h - 2]."""
    fx = np.floor(x)
    fy = np.floor(y)
    ax = np.float32(x - fx)
    ay = np.float32(y - fy)
    i = int(fy) * w + int(fx)
    top = buf[i] + ax * (buf[i + 1] - buf[i])
    bot = buf[i + w] + ax * (buf[i + w + 1] - buf[i + w])
    return top + ay * (bot - top)


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _window(buf, off, h, w, x, y, half, out):  # pragma: no cover - compiled
    """Bilinear samples of the (2 half + 1)^2 window centred at (x, y), row by row.

    The offsets are integers, so all samples share the same bilinear weights;
    windows that fit inside the image take that fast path.
    """
    fx = np.floor(x)
    fy = np.floor(y)
    x0 = int(fx) - half
    y0 = int(fy) - half
    side = 2 * half + 1
    ax = x - fx
    ay = y - fy
    w00 = np.float32((1.0 - ax) * (1.0 - ay))
    w01 = np.float32(ax * (1.0 - ay))
    w10 = np.float32((1.0 - ax) * ay)
    w11 = np.float32(ax * ay)
    k = 0
    if x0 >= 0 and y0 >= 0 and x0 + side < w and y0 + side < h:
        for r in range(side):
            i = off + (y0 + r) * w + x0
            for c in range(side):
                out[k] = (
                    w00 * buf[i + c]
                    + w01 * buf[i + c + 1]
                    + w10 * buf[i + c + w]
                    + (w11 * buf[i + c + w + 1])
                )
                k += 1
    else:
        # near the border: the same weights with clamped indices, which is bilinear
        # sampling of the image with its border replicated (as `_sample` does)
        for r in range(side):
            r0 = min(max(y0 + r, 0), h - 1)
            r1 = min(max(y0 + r + 1, 0), h - 1)
            i0 = off + r0 * w
            i1 = off + r1 * w
            for c in range(side):
                c0 = min(max(x0 + c, 0), w - 1)
                c1 = min(max(x0 + c + 1, 0), w - 1)
                out[k] = (
                    w00 * buf[i0 + c0]
                    + w01 * buf[i0 + c1]
                    + w10 * buf[i1 + c0]
                    + w11 * buf[i1 + c1]
                )
                k += 1


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _scharr(ext, side, tpl, tgx, tgy):  # pragma: no cover - compiled
    """Inner window and Scharr gradients (scale 1/32) of a window with a one-pixel rim."""
    s = side + 2
    a = np.float32(3.0 / 32.0)
    b = np.float32(10.0 / 32.0)
    k = 0
    for r in range(side):
        i = (r + 1) * s + 1
        for c in range(side):
            j = i + c
            tpl[k] = ext[j]
            tgx[k] = a * (ext[j - s + 1] - ext[j - s - 1] + ext[j + s + 1] - ext[j + s - 1]) + b * (
                ext[j + 1] - ext[j - 1]
            )
            tgy[k] = a * (ext[j + s - 1] - ext[j - s - 1] + ext[j + s + 1] - ext[j - s + 1]) + b * (
                ext[j + s] - ext[j - s]
            )
            k += 1


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _center(values):  # pragma: no cover - compiled
    """Subtract the mean in place."""
    acc = 0.0
    for k in range(len(values)):
        acc += values[k]
    mean = np.float32(acc / len(values))
    for k in range(len(values)):
        values[k] -= mean


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _center_spread(values):  # pragma: no cover - compiled
    """Subtract the mean of a float64 window in place; return its standard deviation."""
    n = len(values)
    mean = 0.0
    for k in range(n):
        mean += values[k]
    mean /= n
    var = 0.0
    for k in range(n):
        values[k] -= mean
        var += values[k] * values[k]
    return np.sqrt(var / n)


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def load_warp(affine, centers, i):  # pragma: no cover - compiled
    """Feature i's warp ``x -> c + A x`` from the (N, 4) and (N, 2) buffers (A row-major, c)."""
    return affine[i, 0], affine[i, 1], affine[i, 2], affine[i, 3], centers[i, 0], centers[i, 1]


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def store_warp(affine, centers, i, a11, a12, a21, a22, cx, cy):  # pragma: no cover - compiled
    """Write feature i's warp back into the buffers `load_warp` reads."""
    affine[i, 0], affine[i, 1], affine[i, 2], affine[i, 3] = a11, a12, a21, a22
    centers[i, 0], centers[i, 1] = cx, cy


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def steepest_descent(gx, gy, ox, oy, out):  # pragma: no cover - compiled
    """Steepest-descent vector ``(gx ox, gx oy, gy ox, gy oy, gx, gy)`` at offset (ox, oy)."""
    out[0], out[1], out[2], out[3], out[4], out[5] = gx * ox, gx * oy, gy * ox, gy * oy, gx, gy


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)
def track_translation(
    img0,
    img1,
    offsets,
    heights,
    widths,
    half,
    max_iter,
    epsilon,
    min_eigenvalue,
    bias,
    points,
    guess,
    out,
    status,
    min_eig,
):  # pragma: no cover - compiled
    """Pyramidal translation Lucas-Kanade (Bouguet's formulation) for every point.

    For each point, coarsest level first: the window of `img0` around the point
    (its template) and the template gradients give the 2 x 2 matrix G; Newton
    steps ``delta = G^-1 sum grad T (T - J)`` with J the window of `img1` at
    the current displacement refine the displacement until ``|delta| <
    epsilon``; the displacement doubles from one level to the next finer one.
    With `bias` the brightness offset of the window is estimated jointly (the
    windows and the template gradients are taken relative to their means).

    The template gradients are the Scharr derivatives (``[3, 10, 3] / 32``
    smoothing times ``[-1, 0, 1] / 2`` differences) of a window one pixel
    larger: filtering and bilinear interpolation at a fixed sub-pixel offset
    commute, so this equals sampling Scharr gradient images, at a third of the
    memory reads.
    """
    nlev = len(offsets)
    n = points.shape[0]
    side = 2 * half + 1
    npix = side * side
    ext_side = side + 2
    ext = np.empty(ext_side * ext_side, np.float32)
    tpl = np.empty(npix, np.float32)
    tgx = np.empty(npix, np.float32)
    tgy = np.empty(npix, np.float32)
    jv = np.empty(npix, np.float32)
    for i in range(n):
        x0 = points[i, 0]
        y0 = points[i, 1]
        scale = 0.5 ** (nlev - 1)
        dx = guess[i, 0] * scale
        dy = guess[i, 1] * scale
        st = TRACKED
        lam = 0.0
        for lev in range(nlev - 1, -1, -1):
            s = 0.5**lev
            px = x0 * s
            py = y0 * s
            h = heights[lev]
            w = widths[lev]
            off = offsets[lev]
            _window(img0, off, h, w, px, py, half + 1, ext)
            _scharr(ext, side, tpl, tgx, tgy)
            if bias:
                _center(tpl)
                _center(tgx)
                _center(tgy)
            sxx = np.float32(0.0)
            sxy = np.float32(0.0)
            syy = np.float32(0.0)
            for k in range(npix):
                sxx += tgx[k] * tgx[k]
                sxy += tgx[k] * tgy[k]
                syy += tgy[k] * tgy[k]
            gxx = np.float64(sxx)
            gxy = np.float64(sxy)
            gyy = np.float64(syy)
            det = gxx * gyy - gxy * gxy
            tr = 0.5 * (gxx + gyy)
            disc = np.sqrt(max(0.25 * (gxx - gyy) ** 2 + gxy * gxy, 0.0))
            lam = (tr - disc) / npix
            if lam < min_eigenvalue or det <= 1e-12 * max(gxx * gyy, 1e-30) or det <= 0.0:
                # too little texture: the feature dies at the finest level; at a
                # coarser one the level is skipped (as in Bouguet's implementation)
                if lev == 0:
                    st = SMALL_EIGENVALUE
                    break
                dx *= 2.0
                dy *= 2.0
                continue
            pdx = 0.0
            pdy = 0.0
            for it in range(max_iter):
                _window(img1, off, h, w, px + dx, py + dy, half, jv)
                if bias:
                    _center(jv)
                sbx = np.float32(0.0)
                sby = np.float32(0.0)
                for k in range(npix):
                    e = tpl[k] - jv[k]
                    sbx += e * tgx[k]
                    sby += e * tgy[k]
                bx = np.float64(sbx)
                by = np.float64(sby)
                ddx = (gyy * bx - gxy * by) / det
                ddy = (gxx * by - gxy * bx) / det
                if it > 0 and abs(ddx + pdx) < epsilon and abs(ddy + pdy) < epsilon:
                    # oscillation between two positions: settle in the middle
                    dx += 0.5 * ddx
                    dy += 0.5 * ddy
                    break
                dx += ddx
                dy += ddy
                pdx = ddx
                pdy = ddy
                if ddx * ddx + ddy * ddy < epsilon * epsilon:
                    break
            if lev > 0:
                dx *= 2.0
                dy *= 2.0
        nx = x0 + dx
        ny = y0 + dy
        if st == TRACKED and not (
            np.isfinite(nx)
            and np.isfinite(ny)
            and nx >= 0.0
            and ny >= 0.0
            and nx <= widths[0] - 1.0
            and ny <= heights[0] - 1.0
        ):
            st = OUT_OF_BOUNDS
        out[i, 0] = nx
        out[i, 1] = ny
        status[i] = st
        min_eig[i] = lam


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)
def track_affine(
    img,
    height,
    width,
    half,
    max_iter,
    epsilon,
    templates,
    tgrad_x,
    tgrad_y,
    hessian_inv,
    affine,
    centers,
    dissimilarity,
    spread,
    status,
):  # pragma: no cover - compiled
    """Affine alignment of each feature's first-appearance window with the current image.

    Inverse compositional Gauss-Newton (Baker & Matthews) on the warp
    ``x -> c + A x`` of the window offsets x. Both windows are normalised to
    zero mean and unit variance, so gain and bias changes do not count. The
    template's steepest-descent images and inverse Hessian are fixed at the
    feature's birth. `affine` (N, 4) and `centers` (N, 2) hold the initial
    guesses and receive the result; `dissimilarity` receives the RMS residual
    at the final parameters and `spread` the standard deviation of the warped
    window there.
    """
    n = centers.shape[0]
    side = 2 * half + 1
    npix = side * side
    jv = np.empty(npix, np.float64)
    bb = np.empty(6, np.float64)
    for i in range(n):
        a11, a12, a21, a22, cx, cy = load_warp(affine, centers, i)
        st = TRACKED
        diss = np.inf
        sd = 0.0
        it = 0
        done = False
        while True:
            sample_window(img, height, width, a11, a12, a21, a22, cx, cy, half, jv)
            sd = _center_spread(jv)
            if sd < 1e-6:
                st = LARGE_DISSIMILARITY
                break
            res2 = 0.0
            for r in range(6):
                bb[r] = 0.0
            k = 0
            for oy in range(-half, half + 1):
                for ox in range(-half, half + 1):
                    e = jv[k] / sd - templates[i, k]
                    res2 += e * e
                    gx = tgrad_x[i, k]
                    gy = tgrad_y[i, k]
                    bb[0] += gx * ox * e
                    bb[1] += gx * oy * e
                    bb[2] += gy * ox * e
                    bb[3] += gy * oy * e
                    bb[4] += gx * e
                    bb[5] += gy * e
                    k += 1
            diss = np.sqrt(res2 / npix)
            if done or it >= max_iter:
                break
            it += 1
            # delta p = H^-1 b, then compose with the inverse of the increment:
            # A' = A (I + dA)^-1, c' = c - A' dc
            d0 = 0.0
            d1 = 0.0
            d2 = 0.0
            d3 = 0.0
            d4 = 0.0
            d5 = 0.0
            for c in range(6):
                d0 += hessian_inv[i, c] * bb[c]
                d1 += hessian_inv[i, 6 + c] * bb[c]
                d2 += hessian_inv[i, 12 + c] * bb[c]
                d3 += hessian_inv[i, 18 + c] * bb[c]
                d4 += hessian_inv[i, 24 + c] * bb[c]
                d5 += hessian_inv[i, 30 + c] * bb[c]
            a11, a12, a21, a22, cx, cy, ok = compose_inverse_increment(
                a11, a12, a21, a22, cx, cy, d0, d1, d2, d3, d4, d5
            )
            if not ok:
                st = BAD_AFFINE
                break
            step = d4 * d4 + d5 * d5 + (d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3) * (half * half)
            # once converged, one more pass evaluates the residual at the final parameters
            done = step < epsilon * epsilon
        st = final_status(st, a11, a12, a21, a22, cx, cy, height, width)
        store_warp(affine, centers, i, a11, a12, a21, a22, cx, cy)
        dissimilarity[i] = diss
        spread[i] = sd
        status[i] = st


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)
def sample_window(img, height, width, a11, a12, a21, a22, cx, cy, half, out):  # pragma: no cover
    """Sample the affinely warped (2 half + 1)^2 window centred at (cx, cy) into `out`, row-major.

    The warped window is a parallelogram, inside the image iff its corners are; then the
    unchecked bilinear sampler is used, otherwise the border-clamping one.
    """
    ex = abs(a11 * half) + abs(a12 * half)
    ey = abs(a21 * half) + abs(a22 * half)
    inside = cx - ex >= 0.0 and cy - ey >= 0.0 and cx + ex < width - 2.0 and cy + ey < height - 2.0
    k = 0
    for oy in range(-half, half + 1):
        bx = cx + a12 * oy
        by = cy + a22 * oy
        for ox in range(-half, half + 1):
            if inside:
                out[k] = _sample_inside(img, width, bx + a11 * ox, by + a21 * ox)
            else:
                out[k] = _sample(img, 0, height, width, bx + a11 * ox, by + a21 * ox)
            k += 1


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)
def compose_inverse_increment(
    a11, a12, a21, a22, cx, cy, d0, d1, d2, d3, d4, d5
):  # pragma: no cover
    """Inverse compositional update: the warp composed with the inverse of the increment.

    Returns the new (a11, a12, a21, a22, cx, cy) and False when the increment is singular
    (the warp is then returned unchanged).
    """
    m11 = 1.0 + d0
    m12 = d1
    m21 = d2
    m22 = 1.0 + d3
    det = m11 * m22 - m12 * m21
    if not (abs(det) > 1e-6):
        return a11, a12, a21, a22, cx, cy, False
    i11 = m22 / det
    i12 = -m12 / det
    i21 = -m21 / det
    i22 = m11 / det
    n11 = a11 * i11 + a12 * i21
    n12 = a11 * i12 + a12 * i22
    n21 = a21 * i11 + a22 * i21
    n22 = a21 * i12 + a22 * i22
    return n11, n12, n21, n22, cx - (n11 * d4 + n12 * d5), cy - (n21 * d4 + n22 * d5), True


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)
def final_status(st, a11, a12, a21, a22, cx, cy, height, width):  # pragma: no cover
    """A tracked feature's status after its last iteration: degenerate warp or out of bounds."""
    det = a11 * a22 - a12 * a21
    if st == TRACKED and not (np.isfinite(det) and 0.1 < det < 10.0):
        return BAD_AFFINE
    if st == TRACKED and not (
        np.isfinite(cx)
        and np.isfinite(cy)
        and 0.0 <= cx <= width - 1.0
        and 0.0 <= cy <= height - 1.0
    ):
        return OUT_OF_BOUNDS
    return st


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)
def sample_templates(
    img, gx, gy, height, width, half, points, templates, tgrad_x, tgrad_y, hessian, spread
):  # pragma: no cover - compiled
    """Normalised windows, their gradients and the 6 x 6 Gauss-Newton Hessians at birth.

    The window of `img` around each point is normalised to zero mean and unit
    variance (its standard deviation goes to `spread`); the gradients are
    divided by the same deviation. ``hessian[i]`` (flattened row-major) is
    ``sum_x s(x) s(x)^T`` with the steepest-descent vector
    ``s = (gx ox, gx oy, gy ox, gy oy, gx, gy)`` of the window offset (ox, oy).
    """
    n = points.shape[0]
    side = 2 * half + 1
    npix = side * side
    tv = np.empty(npix, np.float64)
    sdv = np.empty(6, np.float64)
    for i in range(n):
        _window(img, 0, height, width, points[i, 0], points[i, 1], half, tv)
        sd = _center_spread(tv)
        spread[i] = sd
        inv = 1.0 / sd if sd > 0.0 else 0.0
        _window(gx, 0, height, width, points[i, 0], points[i, 1], half, tgrad_x[i])
        _window(gy, 0, height, width, points[i, 0], points[i, 1], half, tgrad_y[i])
        for r in range(36):
            hessian[i, r] = 0.0
        k = 0
        for oy in range(-half, half + 1):
            for ox in range(-half, half + 1):
                templates[i, k] = tv[k] * inv
                a = tgrad_x[i, k] * inv
                b = tgrad_y[i, k] * inv
                tgrad_x[i, k] = a
                tgrad_y[i, k] = b
                steepest_descent(a, b, ox, oy, sdv)
                for r in range(6):
                    for c in range(6):
                        hessian[i, 6 * r + c] += sdv[r] * sdv[c]
                k += 1
