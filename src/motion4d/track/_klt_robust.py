"""Numba kernel of the KLT tracker's robust affine consistency fit.

The least-squares fit is `motion4d.track._klt_kernels.track_affine`; this one
down-weights the pixels of another surface in the window (see `track_affine_robust`).
Same buffer layout and status codes as `motion4d.track._klt_kernels`.
"""

from __future__ import annotations

import numba
import numpy as np

from motion4d.track._klt_kernels import (
    _FASTMATH,
    BAD_AFFINE,
    LARGE_DISSIMILARITY,
    TRACKED,
    compose_inverse_increment,
    final_status,
    load_warp,
    sample_window,
    steepest_descent,
    store_warp,
)


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)
def track_affine_robust(
    img,
    height,
    width,
    half,
    max_iter,
    epsilon,
    min_inliers,
    templates,
    tgrad_x,
    tgrad_y,
    affine,
    centers,
    dissimilarity,
    inlier_fraction,
    spread,
    status,
):  # pragma: no cover - compiled
    """`track_affine` with a robust error: pixels of another surface are down-weighted.

    Iteratively reweighted inverse-compositional Gauss-Newton (Baker & Matthews,
    "Lucas-Kanade 20 years on", part 2; Hager & Belhumeur 1998 for occlusion):
    in each iteration the gain and bias of the current window with respect to the
    template are estimated on the weighted pixels (ratio of weighted standard
    deviations, difference of weighted means; in the first iteration from medians
    and median absolute deviations, refined by two reweighting rounds, so that a
    high-contrast occluder cannot set them), the residual ``e`` of every pixel is
    scaled by a robust spread ``s = 1.4826 median |e|`` (at least 0.05, the level
    of bilinear interpolation error in normalised units) and Tukey's biweight
    ``w = (1 - (e / 4.685 s)^2)^2`` weights the Hessian ``sum w s s^T`` (solved
    per iteration) and the gradient. `dissimilarity` receives the weighted RMS
    residual, `inlier_fraction` the share of pixels within ``4.685 s`` (the fit
    stops when it falls below `min_inliers`: the window shows mostly another
    surface), `spread` the
    weighted standard deviation of the warped window.
    """
    n = centers.shape[0]
    side = 2 * half + 1
    npix = side * side
    jv = np.empty(npix, np.float64)
    ev = np.empty(npix, np.float64)
    wv = np.empty(npix, np.float64)
    absr = np.empty(npix, np.float64)
    bb = np.empty(6, np.float64)
    hh = np.empty((6, 6), np.float64)
    sdv = np.empty(6, np.float64)
    for i in range(n):
        a11, a12, a21, a22, cx, cy = load_warp(affine, centers, i)
        st = TRACKED
        diss = np.inf
        frac = 0.0
        sd = 0.0
        it = 0
        done = False
        t_med = np.median(templates[i])
        for k in range(npix):
            absr[k] = abs(templates[i, k] - t_med)
        t_mad = 1.4826 * np.median(absr)
        if not t_mad > 1e-9:
            t_mad = 1.0
        inl = 0
        gain = 0.0
        while True:
            sample_window(img, height, width, a11, a12, a21, a22, cx, cy, half, jv)
            # gain and bias: from medians at the start, then on the weighted pixels
            for rnd in range(3 if it == 0 else 1):
                if it == 0 and rnd == 0:
                    mj = np.median(jv)
                    for k in range(npix):
                        absr[k] = abs(jv[k] - mj)
                    sd = 1.4826 * np.median(absr)
                    mt = t_med
                    gain = sd / t_mad
                else:
                    sw = 0.0
                    mj = 0.0
                    mt = 0.0
                    for k in range(npix):
                        sw += wv[k]
                        mj += wv[k] * jv[k]
                        mt += wv[k] * templates[i, k]
                    if not sw > 1e-9:
                        break
                    mj /= sw
                    mt /= sw
                    vj = 0.0
                    vt = 0.0
                    for k in range(npix):
                        vj += wv[k] * (jv[k] - mj) ** 2
                        vt += wv[k] * (templates[i, k] - mt) ** 2
                    sd = np.sqrt(vj / sw)
                    gain = sd / np.sqrt(vt / sw) if vt > 1e-12 else 0.0
                if not (sd > 1e-6 and gain > 1e-9):
                    break
                for k in range(npix):
                    ev[k] = (jv[k] - mj) / gain + mt - templates[i, k]
                    absr[k] = abs(ev[k])
                scale = max(1.4826 * np.median(absr), 0.05)
                cut = 4.685 * scale
                inl = 0
                for k in range(npix):
                    u = ev[k] / cut
                    if u * u < 1.0:
                        wv[k] = (1.0 - u * u) ** 2
                        inl += 1
                    else:
                        wv[k] = 0.0
            if not (sd > 1e-6 and gain > 1e-9 and inl > 0):
                st = LARGE_DISSIMILARITY
                break
            res2 = 0.0
            sw = 0.0
            for r in range(6):
                bb[r] = 0.0
                for c in range(6):
                    hh[r, c] = 0.0
            k = 0
            for oy in range(-half, half + 1):
                for ox in range(-half, half + 1):
                    wk = wv[k]
                    if wk > 0.0:
                        e = ev[k]
                        sw += wk
                        res2 += wk * e * e
                        gx = tgrad_x[i, k]
                        gy = tgrad_y[i, k]
                        steepest_descent(gx, gy, ox, oy, sdv)
                        for r in range(6):
                            bb[r] += wk * sdv[r] * e
                            for c in range(r, 6):
                                hh[r, c] += wk * sdv[r] * sdv[c]
                    k += 1
            frac = inl / npix
            diss = np.sqrt(res2 / sw) if sw > 0.0 else np.inf
            if done or it >= max_iter or frac < min_inliers:
                break
            it += 1
            for r in range(6):
                for c in range(r):
                    hh[r, c] = hh[c, r]
            if not abs(np.linalg.det(hh)) > 1e-18:
                st = BAD_AFFINE
                break
            dp = np.linalg.solve(hh, bb)
            a11, a12, a21, a22, cx, cy, ok = compose_inverse_increment(
                a11, a12, a21, a22, cx, cy, dp[0], dp[1], dp[2], dp[3], dp[4], dp[5]
            )
            if not ok:
                st = BAD_AFFINE
                break
            step = (
                dp[4] ** 2
                + dp[5] ** 2
                + (dp[0] ** 2 + dp[1] ** 2 + dp[2] ** 2 + dp[3] ** 2) * (half * half)
            )
            done = step < epsilon * epsilon
        st = final_status(st, a11, a12, a21, a22, cx, cy, height, width)
        store_warp(affine, centers, i, a11, a12, a21, a22, cx, cy)
        dissimilarity[i] = diss
        inlier_fraction[i] = frac
        spread[i] = sd
        status[i] = st
