"""Median filtering of flow fields: the plain 5 x 5 median and the weighted non-local median.

Sun, Roth and Black [1]_ show that median filtering the flow after every warping step is
what makes classical methods accurate, and that it approximately optimises a non-local
term over the flow; their Classic+NL method replaces it, near motion boundaries, by a
median weighted by spatial distance, intensity similarity and occlusion state.

References
----------
.. [1] D. Sun, S. Roth and M. J. Black, "A quantitative analysis of current practices in
   optical flow estimation and the principles behind them", IJCV 106(2):115-137, 2014.
"""

from __future__ import annotations

import numpy as np

from motion4d._validate import check_flow, check_image

__all__ = ["median_filter_flow", "occlusion_likelihood", "weighted_median_filter_flow"]


def median_filter_flow(flow: np.ndarray, *, size: int = 5) -> np.ndarray:
    """Median-filter each flow component over a `size` x `size` window.

    Parameters
    ----------
    flow : ndarray of shape (H, W, 2)
    size : {3, 5}, default 5
        Window side (replicated border).

    Returns
    -------
    ndarray of shape (H, W, 2), float32
    """
    f = check_flow(flow)
    if size not in (3, 5):
        raise ValueError(f"size must be 3 or 5; got {size!r}")
    if np.isnan(f).any():
        raise ValueError("flow must not contain NaN")
    return median_flow(f, size)


def median_flow(flow: np.ndarray, size: int) -> np.ndarray:
    """Median of each flow component in a size x size window: `median_filter_flow`'s solver."""
    import cv2

    out = np.empty_like(flow)
    for c in range(2):
        out[..., c] = cv2.medianBlur(np.ascontiguousarray(flow[..., c]), size)
    return out


def occlusion_likelihood(
    flow: np.ndarray,
    residual: np.ndarray,
    *,
    sigma_divergence: float = 0.3,
    sigma_residual: float = 20.0,
) -> np.ndarray:
    """Soft visibility of each pixel from flow divergence and brightness residual.

    ``o = exp(-min(div, 0)^2 / (2 sigma_d^2)) * exp(-r^2 / (2 sigma_r^2))``: compression
    of the flow (negative divergence) and a large residual after warping both hint at
    occlusion ([1]_, Eq. 9). Values lie in (0, 1]; 1 means surely visible.

    Parameters
    ----------
    flow : ndarray of shape (H, W, 2)
    residual : ndarray of shape (H, W)
        ``I1(x + flow) - I0(x)``, on a [0, 255] intensity scale.
    sigma_divergence, sigma_residual : float
        Scales of the two terms (defaults of [1]_).

    Returns
    -------
    ndarray of shape (H, W), float32
    """
    f = check_flow(flow)
    r = np.asarray(residual, np.float32)
    if r.shape != f.shape[:2]:
        raise ValueError(f"residual must have shape {f.shape[:2]}; got {r.shape}")
    return occlusion_weights(f, r, sigma_divergence, sigma_residual)


def occlusion_weights(flow: np.ndarray, residual: np.ndarray, sd: float, sr: float) -> np.ndarray:
    """Occlusion likelihood (divergence, residual), floored: `occlusion_likelihood`'s solver."""
    div = np.gradient(flow[..., 0], axis=1) + np.gradient(flow[..., 1], axis=0)
    div = np.minimum(div, 0.0)
    out = np.exp(-(div * div) / (2.0 * sd * sd) - (residual * residual) / (2.0 * sr * sr))
    return np.maximum(out, 1e-6).astype(np.float32)


def _boundary_mask(flow: np.ndarray, dilate: int) -> np.ndarray:
    """Pixels near flow discontinuities: thinned Sobel edges of u or v, dilated.

    Edges follow MATLAB's ``edge(., 'sobel')`` used by [1]_: squared gradient magnitude
    above 4 times its mean, thinned to the local maxima across the edge direction.
    """
    import cv2

    mask = np.zeros(flow.shape[:2], bool)
    for c in range(2):
        gx = cv2.Sobel(flow[..., c], cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(flow[..., c], cv2.CV_32F, 0, 1, ksize=3)
        mag2 = gx * gx + gy * gy
        strong = mag2 > 4.0 * float(mag2.mean()) + 1e-12
        pad = np.pad(mag2, 1, mode="edge")
        horiz = (mag2 >= pad[1:-1, :-2]) & (mag2 >= pad[1:-1, 2:])
        vert = (mag2 >= pad[:-2, 1:-1]) & (mag2 >= pad[2:, 1:-1])
        thin = np.where(np.abs(gx) >= np.abs(gy), horiz, vert)
        mask |= strong & thin
    if dilate > 1 and mask.any():
        kernel = np.ones((dilate, dilate), np.uint8)
        mask = cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)
    return mask


def weighted_median_filter_flow(
    flow: np.ndarray,
    guide: np.ndarray,
    *,
    occlusion: np.ndarray | None = None,
    radius: int = 7,
    sigma_spatial: float = 7.0,
    sigma_intensity: float = 7.0,
    size: int = 5,
) -> np.ndarray:
    """Weighted non-local median of a flow field near motion boundaries ([1]_, Sec. 4).

    Near flow discontinuities (Sobel edges of u or v, dilated by `size`), each component is
    replaced by the weighted median of its (2 `radius` + 1)^2 neighbourhood with weights
    ``exp(-|i - j|^2 / (2 sigma_spatial^2) - (I_i - I_j)^2 / (2 sigma_intensity^2)) o_j / o_i``;
    elsewhere it is the plain `size` x `size` median.

    Parameters
    ----------
    flow : ndarray of shape (H, W, 2)
    guide : ndarray of shape (H, W)
        Gray image of the first frame on a [0, 255] scale (uint8 images are used as is).
    occlusion : ndarray of shape (H, W), optional
        Visibility in (0, 1] (see `occlusion_likelihood`); all ones when omitted.
    radius : int, default 7
        Half-size of the non-local window (15 x 15 in [1]_).
    sigma_spatial, sigma_intensity : float, default 7
        Spatial and intensity scales of the weights ([1]_ uses 7 and 7 / 255 * 255).
    size : {3, 5}, default 5
        Plain median window and dilation of the boundary mask.

    Returns
    -------
    ndarray of shape (H, W, 2), float32
    """
    f = check_flow(flow)
    if np.isnan(f).any():
        raise ValueError("flow must not contain NaN")
    g = np.asarray(guide)
    if g.shape != f.shape[:2]:
        raise ValueError(f"guide must have shape {f.shape[:2]}; got {g.shape}")
    g = check_image(g, "guide", min_size=1)
    if np.asarray(guide).dtype == np.uint8:
        g = g * np.float32(255.0)
    if occlusion is None:
        occ = np.ones(f.shape[:2], np.float32)
    else:
        occ = np.asarray(occlusion, np.float32)
        if occ.shape != f.shape[:2] or not (occ > 0).all():
            raise ValueError("occlusion must have the flow's size and values in (0, 1]")
    if int(radius) != radius or radius < 1:
        raise ValueError(f"radius must be a positive integer; got {radius!r}")
    if size not in (3, 5):
        raise ValueError(f"size must be 3 or 5; got {size!r}")
    return weighted_median_flow(f, g, occ, int(radius), sigma_spatial, sigma_intensity, size)


def weighted_median_flow(
    flow: np.ndarray,
    guide: np.ndarray,
    occlusion: np.ndarray,
    radius: int,
    sigma_spatial: float,
    sigma_intensity: float,
    size: int,
) -> np.ndarray:
    """Weighted median of the flow: the solver of `weighted_median_filter_flow`."""
    from motion4d.flow._variational_numba import _weighted_median_flow

    mask = _boundary_mask(flow, size)
    out = median_flow(flow, size)
    if mask.any():
        wm = _weighted_median_flow(
            np.ascontiguousarray(flow),
            np.ascontiguousarray(guide, np.float32),
            np.ascontiguousarray(occlusion, np.float32),
            mask,
            radius,
            sigma_spatial,
            sigma_intensity,
        )
        out[mask] = wm[mask]
    return out
