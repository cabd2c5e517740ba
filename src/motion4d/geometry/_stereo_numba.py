"""Numba kernels of the stereo matchers: matching costs, SGM path aggregation, refinement.

Internal to `motion4d.geometry.stereo`; every function takes validated, contiguous arrays
(images float32 (H, W), cost volumes float32 (H, W, D)) and never validates again.
"""

from __future__ import annotations

import numpy as np
from numba import njit

INVALID = np.float32(np.nan)


@njit(cache=True)
def _popcount64(v):  # pragma: no cover - compiled
    v = v - ((v >> np.uint64(1)) & np.uint64(0x5555555555555555))
    v = (v & np.uint64(0x3333333333333333)) + ((v >> np.uint64(2)) & np.uint64(0x3333333333333333))
    v = (v + (v >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return (v * np.uint64(0x0101010101010101)) >> np.uint64(56)


@njit(cache=True)
def census_transform(image, radius_y, radius_x):  # pragma: no cover - compiled
    """Bit string of ``neighbour < centre`` over a (2ry+1) x (2rx+1) window (borders clamped)."""
    h, w = image.shape
    out = np.zeros((h, w), dtype=np.uint64)
    for y in range(h):
        for x in range(w):
            c = image[y, x]
            bits = np.uint64(0)
            for dy in range(-radius_y, radius_y + 1):
                yy = min(max(y + dy, 0), h - 1)
                for dx in range(-radius_x, radius_x + 1):
                    if dy == 0 and dx == 0:
                        continue
                    xx = min(max(x + dx, 0), w - 1)
                    bits = bits << np.uint64(1)
                    if image[yy, xx] < c:
                        bits = bits | np.uint64(1)
            out[y, x] = bits
    return out


@njit(cache=True)
def census_cost(census_left, census_right, num_disparities):  # pragma: no cover - compiled
    """C(y, x, d) = Hamming(census_left[y, x], census_right[y, x - d]); x - d < 0 clamps to 0."""
    h, w = census_left.shape
    cost = np.empty((h, w, num_disparities), dtype=np.float32)
    for y in range(h):
        for x in range(w):
            a = census_left[y, x]
            for d in range(num_disparities):
                xr = max(x - d, 0)
                cost[y, x, d] = np.float32(_popcount64(a ^ census_right[y, xr]))
    return cost


@njit(cache=True)
def _half_range(row, x):  # pragma: no cover - compiled
    """Min and max of the linear interpolation of `row` over [x - 1/2, x + 1/2] (BT 1998)."""
    w = row.shape[0]
    c = row[x]
    lo = 0.5 * (c + row[max(x - 1, 0)])
    hi = 0.5 * (c + row[min(x + 1, w - 1)])
    mn = min(c, min(lo, hi))
    mx = max(c, max(lo, hi))
    return mn, mx


@njit(cache=True)
def bt_cost(left, right, num_disparities):  # pragma: no cover - compiled
    """Birchfield-Tomasi sampling-insensitive dissimilarity of gray images, (H, W, D)."""
    h, w = left.shape
    cost = np.empty((h, w, num_disparities), dtype=np.float32)
    lmin = np.empty(w, dtype=np.float32)
    lmax = np.empty(w, dtype=np.float32)
    rmin = np.empty(w, dtype=np.float32)
    rmax = np.empty(w, dtype=np.float32)
    for y in range(h):
        lrow = left[y]
        rrow = right[y]
        for x in range(w):
            lmin[x], lmax[x] = _half_range(lrow, x)
            rmin[x], rmax[x] = _half_range(rrow, x)
        for x in range(w):
            il = lrow[x]
            for d in range(num_disparities):
                xr = max(x - d, 0)
                ir = rrow[xr]
                d_lr = max(0.0, max(il - rmax[xr], rmin[xr] - il))
                d_rl = max(0.0, max(ir - lmax[x], lmin[x] - ir))
                cost[y, x, d] = np.float32(min(d_lr, d_rl))
    return cost


@njit(cache=True)
def aggregate_path(cost, guide, dy, dx, p1, p2, adaptive, total, buf):  # pragma: no cover
    """Add the path cost L_r of direction r = (dy, dx) to `total` (Hirschmuller 2008, eq. 13).

    L_r(p, d) = C(p, d) + min(L_r(p - r, d), L_r(p - r, d +- 1) + P1, min_i L_r(p - r, i) + P2)
    - min_k L_r(p - r, k); with `adaptive`, P2 = max(P1, P2' / |I(p) - I(p - r)|) (gray values).
    """
    h, w, nd = cost.shape
    for iy in range(h):
        y = iy if dy >= 0 else h - 1 - iy
        for ix in range(w):
            x = ix if dx >= 0 else w - 1 - ix
            py = y - dy
            px = x - dx
            if py < 0 or py >= h or px < 0 or px >= w:
                for d in range(nd):
                    v = cost[y, x, d]
                    buf[y, x, d] = v
                    total[y, x, d] += v
                continue
            mn = buf[py, px, 0]
            for d in range(1, nd):
                if buf[py, px, d] < mn:
                    mn = buf[py, px, d]
            pen2 = p2
            if adaptive:
                g = abs(guide[y, x] - guide[py, px])
                if g > 1.0:
                    pen2 = p2 / g
                if pen2 < p1:
                    pen2 = p1
            for d in range(nd):
                v = buf[py, px, d]
                if d > 0:
                    v = min(v, buf[py, px, d - 1] + p1)
                if d < nd - 1:
                    v = min(v, buf[py, px, d + 1] + p1)
                v = min(v, mn + pen2)
                val = cost[y, x, d] + v - mn
                buf[y, x, d] = val
                total[y, x, d] += val


@njit(cache=True)
def _subpixel(s, d, nd):  # pragma: no cover - compiled
    if d <= 0 or d >= nd - 1:
        return np.float32(d)
    a = s[d - 1]
    b = s[d]
    c = s[d + 1]
    den = a - 2.0 * b + c
    if den <= 0:
        return np.float32(d)
    return np.float32(d + 0.5 * (a - c) / den)


@njit(cache=True)
def winner_take_all(total, uniqueness, subpixel):  # pragma: no cover - compiled
    """Left and right disparity maps from an aggregated volume S (H, W, D); NaN = not unique.

    The left map is argmin_d S(y, x, d) with a parabola through d - 1, d, d + 1; a pixel whose
    best cost is not below ``(1 - uniqueness)`` times every cost at |d' - d| > 1 is invalid.
    The right map is argmin_d S(y, x + d, d) over x + d < W (Hirschmuller 2008, sec. 2.5).
    """
    h, w, nd = total.shape
    left = np.empty((h, w), dtype=np.float32)
    right = np.empty((h, w), dtype=np.float32)
    scale = 1.0 - uniqueness
    for y in range(h):
        for x in range(w):
            s = total[y, x]
            best = 0
            for d in range(1, nd):
                if s[d] < s[best]:
                    best = d
            ok = True
            if uniqueness > 0:
                for d in range(nd):
                    if abs(d - best) > 1 and s[best] > scale * s[d]:
                        ok = False
                        break
            if not ok:
                left[y, x] = INVALID
            elif subpixel:
                left[y, x] = _subpixel(s, best, nd)
            else:
                left[y, x] = np.float32(best)
        for xr in range(w):
            best = 0
            bv = total[y, xr, 0]
            for d in range(1, nd):
                if xr + d >= w:
                    break
                if total[y, xr + d, d] < bv:
                    bv = total[y, xr + d, d]
                    best = d
            right[y, xr] = np.float32(best)
    return left, right


@njit(cache=True)
def median3x3(disp):  # pragma: no cover - compiled
    """3 x 3 median over the valid (finite) neighbours; invalid pixels stay invalid."""
    h, w = disp.shape
    out = np.empty_like(disp)
    vals = np.empty(9, dtype=np.float32)
    for y in range(h):
        for x in range(w):
            if not np.isfinite(disp[y, x]):
                out[y, x] = disp[y, x]
                continue
            n = 0
            for yy in range(max(y - 1, 0), min(y + 2, h)):
                for xx in range(max(x - 1, 0), min(x + 2, w)):
                    v = disp[yy, xx]
                    if np.isfinite(v):
                        i = n  # insertion sort into vals[:n]
                        while i > 0 and vals[i - 1] > v:
                            vals[i] = vals[i - 1]
                            i -= 1
                        vals[i] = v
                        n += 1
            out[y, x] = vals[n // 2]
    return out


@njit(cache=True)
def left_right_check(left, right, max_difference):  # pragma: no cover - compiled
    """Invalidate left disparities whose right match disagrees; classify the failures.

    Returns the checked map and a uint8 map: 0 valid, 1 occluded (the right image sees a
    nearer surface at the match, D_m > D_b), 2 mismatched (Hirschmuller 2008, sec. 2.6).
    """
    h, w = left.shape
    out = left.copy()
    kind = np.zeros((h, w), dtype=np.uint8)
    for y in range(h):
        for x in range(w):
            d = left[y, x]
            if not np.isfinite(d):
                kind[y, x] = 2
                continue
            xr = int(np.floor(x - d + 0.5))
            if xr < 0 or xr >= w:
                out[y, x] = INVALID
                kind[y, x] = 1
                continue
            dm = right[y, xr]
            if abs(dm - d) > max_difference:
                out[y, x] = INVALID
                kind[y, x] = 1 if dm > d else 2
    return out, kind


@njit(cache=True)
def remove_speckles(disp, kind, max_size, max_difference):  # pragma: no cover - compiled
    """Invalidate 4-connected segments (neighbours within `max_difference`) of < `max_size` px."""
    h, w = disp.shape
    label = np.full((h, w), -1, dtype=np.int64)
    stack = np.empty(h * w, dtype=np.int64)
    members = np.empty(h * w, dtype=np.int64)
    out = disp.copy()
    nxt = 0
    for y0 in range(h):
        for x0 in range(w):
            if label[y0, x0] >= 0 or not np.isfinite(disp[y0, x0]):
                continue
            top = 0
            count = 0
            stack[top] = y0 * w + x0
            top += 1
            label[y0, x0] = nxt
            while top > 0:
                top -= 1
                p = stack[top]
                members[count] = p
                count += 1
                y = p // w
                x = p - y * w
                v = disp[y, x]
                for k in range(4):
                    yy = y + (1 if k == 0 else (-1 if k == 1 else 0))
                    xx = x + (1 if k == 2 else (-1 if k == 3 else 0))
                    if yy < 0 or yy >= h or xx < 0 or xx >= w or label[yy, xx] >= 0:
                        continue
                    u = disp[yy, xx]
                    if np.isfinite(u) and abs(u - v) <= max_difference:
                        label[yy, xx] = nxt
                        stack[top] = yy * w + xx
                        top += 1
            if count < max_size:
                for i in range(count):
                    p = members[i]
                    out[p // w, p % w] = INVALID
                    kind[p // w, p % w] = 2
            nxt += 1
    return out


@njit(cache=True)
def fill_invalid(disp, kind):  # pragma: no cover - compiled
    """Fill invalid pixels from the nearest valid pixel along 8 directions (sec. 2.8).

    Occluded pixels (kind 1) take the second lowest of the found values (the background
    continues behind the occluder); mismatched ones (kind 2) the median. A pixel with no
    valid pixel in any direction keeps NaN.
    """
    h, w = disp.shape
    out = disp.copy()
    vals = np.empty(8, dtype=np.float32)
    for y in range(h):
        for x in range(w):
            if np.isfinite(disp[y, x]):
                continue
            n = 0
            for k in range(8):
                dy = (-1, -1, -1, 0, 0, 1, 1, 1)[k]
                dx = (-1, 0, 1, -1, 1, -1, 0, 1)[k]
                yy = y + dy
                xx = x + dx
                while 0 <= yy < h and 0 <= xx < w:
                    v = disp[yy, xx]
                    if np.isfinite(v):
                        vals[n] = v
                        n += 1
                        break
                    yy += dy
                    xx += dx
            if n == 0:
                continue
            srt = np.sort(vals[:n])
            if kind[y, x] == 1:
                out[y, x] = srt[1] if n > 1 else srt[0]
            else:
                out[y, x] = srt[n // 2] if n % 2 else 0.5 * (srt[n // 2 - 1] + srt[n // 2])
    return out
