"""Numba kernels of the fast rasterizer: tile binning, forward and hand-written backward.

They implement exactly the compositing rule of `motion4d.fourd.raster_reference`
(see there). Work is split into image tiles (one thread per tile); inside a tile
the loops run Gaussian-major over the tile's depth-sorted list and, for each
Gaussian, only over the pixels of its padded 3-sigma box, so a pixel never tests
Gaussians that cannot reach it, while every pixel still sees its Gaussians in
front-to-back order. The backward pass walks the same lists back to front,
recovering each pixel's transmittance by division as in [1]_. Per-Gaussian
gradients are accumulated per (tile, Gaussian) entry, each written by one thread
only, then summed, so the result is deterministic.

References
----------
.. [1] B. Kerbl, G. Kopanas, T. Leimkuehler, G. Drettakis, "3D Gaussian Splatting
   for Real-Time Radiance Field Rendering", ACM Transactions on Graphics 42(4), 2023.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# Bounding boxes are widened by this many pixels when binning so that a pixel whose
# power passes the ellipse test is never lost to rounding at the box edge.
_PAD = 0.01


@njit(cache=True)
def bin_gaussians(means2d, extents, order, width, height, tile):  # pragma: no cover - numba
    """Per-tile lists of Gaussians (CSR), each list in the order of `order`."""
    ntx = (width + tile - 1) // tile
    nty = (height + tile - 1) // tile
    n = order.shape[0]
    rect = np.empty((n, 4), dtype=np.int64)
    counts = np.zeros(ntx * nty + 1, dtype=np.int64)
    for k in range(n):
        g = order[k]
        mx, my = means2d[g, 0], means2d[g, 1]
        ex, ey = extents[g, 0] + _PAD, extents[g, 1] + _PAD
        j0 = max(math.ceil(mx - ex - 0.5), 0)
        j1 = min(math.floor(mx + ex - 0.5), width - 1)
        i0 = max(math.ceil(my - ey - 0.5), 0)
        i1 = min(math.floor(my + ey - 0.5), height - 1)
        if j0 > j1 or i0 > i1:
            rect[k, 0] = 1
            rect[k, 1] = 0
            rect[k, 2] = 1
            rect[k, 3] = 0
            continue
        rect[k, 0] = j0 // tile
        rect[k, 1] = j1 // tile
        rect[k, 2] = i0 // tile
        rect[k, 3] = i1 // tile
        for ty in range(rect[k, 2], rect[k, 3] + 1):
            for tx in range(rect[k, 0], rect[k, 1] + 1):
                counts[ty * ntx + tx + 1] += 1
    offsets = np.cumsum(counts)
    entries = np.empty(offsets[-1], dtype=np.int64)
    cursor = offsets[:-1].copy()
    for k in range(n):
        for ty in range(rect[k, 2], rect[k, 3] + 1):
            for tx in range(rect[k, 0], rect[k, 1] + 1):
                t = ty * ntx + tx
                entries[cursor[t]] = order[k]
                cursor[t] += 1
    return offsets, entries


@njit(cache=True, inline="always")
def _tile_box(t, ntx, tile, width, height):  # pragma: no cover - numba
    """Pixel range [x0, x1) x [y0, y1) of tile t (row-major, ntx tiles a row)."""
    ty, tx = t // ntx, t % ntx
    x0, y0 = tx * tile, ty * tile
    return x0, min(x0 + tile, width), y0, min(y0 + tile, height)


@njit(cache=True, inline="always")
def _box(means2d, extents, g, x0, x1, y0, y1):  # pragma: no cover - numba
    """Pixel range [j0, j1] x [i0, i1] of Gaussian g's padded box inside a tile."""
    mx, my = means2d[g, 0], means2d[g, 1]
    ex, ey = extents[g, 0] + _PAD, extents[g, 1] + _PAD
    j0 = max(math.ceil(mx - ex - 0.5), x0)
    j1 = min(math.floor(mx + ex - 0.5), x1 - 1)
    i0 = max(math.ceil(my - ey - 0.5), y0)
    i1 = min(math.floor(my + ey - 0.5), y1 - 1)
    return j0, j1, i0, i1


@njit(parallel=True, cache=True)
def composite_forward(
    means2d,
    conics,
    opacities,
    feats,
    extents,
    offsets,
    entries,
    width,
    height,
    tile,
    cut,
    amin,
    amax,
    tmin,
):  # pragma: no cover - numba
    """Front-to-back compositing, parallel over tiles.

    Inside a tile the loop runs over its depth-sorted Gaussians and, for each, over
    the pixels of its padded box only; every pixel sees its Gaussians in the same
    order and with the same arithmetic as the pixel-by-pixel rule of the reference.
    """
    ntx = (width + tile - 1) // tile
    nty = (height + tile - 1) // tile
    nc = feats.shape[1]
    accum = np.zeros((height, width, nc), dtype=feats.dtype)
    trans = np.ones((height, width), dtype=feats.dtype)
    last = np.zeros((height, width), dtype=np.int64)
    for t in prange(ntx * nty):
        x0, x1, y0, y1 = _tile_box(t, ntx, tile, width, height)
        tw = x1 - x0
        npix = tw * (y1 - y0)
        start, end = offsets[t], offsets[t + 1]
        tr = np.ones(npix)
        acc = np.zeros((npix, nc))
        lst = np.full(npix, start, dtype=np.int64)
        done = np.zeros(npix, dtype=np.bool_)
        ndone = 0
        for e in range(start, end):
            if ndone == npix:
                break
            g = entries[e]
            j0, j1, i0, i1 = _box(means2d, extents, g, x0, x1, y0, y1)
            mx, my = means2d[g, 0], means2d[g, 1]
            a, b, c = conics[g, 0], conics[g, 1], conics[g, 2]
            op = opacities[g]
            for i in range(i0, i1 + 1):
                dy = i + 0.5 - my
                row = (i - y0) * tw - x0
                for j in range(j0, j1 + 1):
                    k = row + j
                    if done[k]:
                        continue
                    dx = j + 0.5 - mx
                    power = 0.5 * (a * dx * dx + c * dy * dy) + b * dx * dy
                    if power > cut or power < 0.0:
                        continue
                    alpha = min(amax, op * math.exp(-power))
                    if alpha < amin:
                        continue
                    test = tr[k] * (1.0 - alpha)
                    if test < tmin:
                        done[k] = True
                        ndone += 1
                        continue
                    w = alpha * tr[k]
                    for ch in range(nc):
                        acc[k, ch] += w * feats[g, ch]
                    tr[k] = test
                    lst[k] = e + 1
        for i in range(y0, y1):
            for j in range(x0, x1):
                k = (i - y0) * tw + j - x0
                trans[i, j] = tr[k]
                last[i, j] = lst[k]
                for ch in range(nc):
                    accum[i, j, ch] = acc[k, ch]
    return accum, trans, last


@njit(parallel=True, cache=True)
def composite_backward(
    means2d,
    conics,
    opacities,
    feats,
    extents,
    offsets,
    entries,
    trans,
    last,
    g_accum,
    g_trans,
    width,
    height,
    tile,
    cut,
    amin,
    amax,
):  # pragma: no cover - numba
    """Gradients per entry: columns (mx, my, a, b, c, opacity, features...).

    Walks each tile's list back to front, Gaussian-major like the forward pass;
    a pixel's transmittance before a Gaussian is recovered by division and the
    colour behind it is kept as a running suffix sum ([1]_, section 6).
    """
    ntx = (width + tile - 1) // tile
    nty = (height + tile - 1) // tile
    nc = feats.shape[1]
    grads = np.zeros((entries.shape[0], 6 + nc), dtype=feats.dtype)
    for t in prange(ntx * nty):
        x0, x1, y0, y1 = _tile_box(t, ntx, tile, width, height)
        tw = x1 - x0
        npix = tw * (y1 - y0)
        start = offsets[t]
        tr = np.empty(npix)
        t_final = np.empty(npix)
        lst = np.empty(npix, dtype=np.int64)
        suffix = np.zeros((npix, nc))
        gfeat = np.empty(nc)
        stop = start
        for i in range(y0, y1):
            for j in range(x0, x1):
                k = (i - y0) * tw + j - x0
                tr[k] = trans[i, j]
                t_final[k] = trans[i, j]
                lst[k] = last[i, j]
                stop = max(stop, last[i, j])
        for e in range(stop - 1, start - 1, -1):
            g = entries[e]
            j0, j1, i0, i1 = _box(means2d, extents, g, x0, x1, y0, y1)
            mx, my = means2d[g, 0], means2d[g, 1]
            a, b, c = conics[g, 0], conics[g, 1], conics[g, 2]
            op = opacities[g]
            g_mx = g_my = g_a = g_b = g_c = g_op = 0.0
            for ch in range(nc):
                gfeat[ch] = 0.0
            for i in range(i0, i1 + 1):
                dy = i + 0.5 - my
                row = (i - y0) * tw - x0
                for j in range(j0, j1 + 1):
                    k = row + j
                    if e >= lst[k]:
                        continue
                    dx = j + 0.5 - mx
                    power = 0.5 * (a * dx * dx + c * dy * dy) + b * dx * dy
                    if power > cut or power < 0.0:
                        continue
                    gauss = math.exp(-power)
                    raw = op * gauss
                    alpha = min(amax, raw)
                    if alpha < amin:
                        continue
                    om = 1.0 - alpha
                    tr[k] = tr[k] / om
                    w = alpha * tr[k]
                    d_alpha = -g_trans[i, j] * t_final[k] / om
                    for ch in range(nc):
                        gch = g_accum[i, j, ch]
                        gfeat[ch] += w * gch
                        d_alpha += gch * (feats[g, ch] * tr[k] - suffix[k, ch] / om)
                        suffix[k, ch] += feats[g, ch] * w
                    if raw <= amax:
                        g_op += d_alpha * gauss
                        d_power = -d_alpha * raw
                        g_mx -= d_power * (a * dx + b * dy)
                        g_my -= d_power * (b * dx + c * dy)
                        g_a += d_power * 0.5 * dx * dx
                        g_b += d_power * dx * dy
                        g_c += d_power * 0.5 * dy * dy
            grads[e, 0] = g_mx
            grads[e, 1] = g_my
            grads[e, 2] = g_a
            grads[e, 3] = g_b
            grads[e, 4] = g_c
            grads[e, 5] = g_op
            for ch in range(nc):
                grads[e, 6 + ch] = gfeat[ch]
    return grads


@njit(cache=True)
def reduce_entries(grads, entries, num):  # pragma: no cover - numba
    """Sum per-entry gradient rows into per-Gaussian rows."""
    out = np.zeros((num, grads.shape[1]), dtype=grads.dtype)
    for e in range(entries.shape[0]):
        g = entries[e]
        for k in range(grads.shape[1]):
            out[g, k] += grads[e, k]
    return out
