"""Horn-Schunck optical flow, single scale or coarse to fine with warping."""

from __future__ import annotations

import numpy as np

from motion4d._validate import check_image_pair, check_positive
from motion4d.flow.gradients import check_gradient_method, gradients_xy
from motion4d.flow.pyramid import coarse_to_fine

__all__ = ["flow_horn_schunck"]

# Neighbourhood average of Horn & Schunck (1981), eq. (8).
_AVERAGE = np.array([[1, 2, 1], [2, 0, 2], [1, 2, 1]], np.float32) / 12.0


def _hs_level(
    level0: np.ndarray,
    warped1: np.ndarray,
    flow: np.ndarray,
    alpha: float,
    num_iter: int,
    gradient: str,
) -> np.ndarray:
    """Jacobi iterations of Horn-Schunck around the current flow; returns the increment."""
    import cv2

    ix, iy = gradients_xy(0.5 * (level0 + warped1), gradient)
    u0, v0 = flow[..., 0], flow[..., 1]
    # linearised data term around the current flow: Ix u + Iy v + c = 0
    c = (warped1 - level0) - ix * u0 - iy * v0
    denom = alpha * alpha + ix * ix + iy * iy
    u, v = u0.copy(), v0.copy()
    for _ in range(num_iter):
        ubar = cv2.filter2D(u, -1, _AVERAGE, borderType=cv2.BORDER_REPLICATE)
        vbar = cv2.filter2D(v, -1, _AVERAGE, borderType=cv2.BORDER_REPLICATE)
        r = (ix * ubar + iy * vbar + c) / denom
        u = ubar - ix * r
        v = vbar - iy * r
    return np.dstack([u - u0, v - v0]).astype(np.float32)


def flow_horn_schunck(
    image0: np.ndarray,
    image1: np.ndarray,
    *,
    alpha: float = 0.02,
    num_iter: int = 100,
    gradient: str = "central",
    num_levels: int | None = None,
    num_warps: int = 2,
) -> np.ndarray:
    """Horn-Schunck flow: brightness constancy plus quadratic smoothness.

    Minimises ``sum (Ix u + Iy v + It)^2 + alpha^2 (|grad u|^2 + |grad v|^2)``
    by the Jacobi iteration of Horn & Schunck [1]_, linearised around the
    current estimate at each warp of a coarse-to-fine pyramid.

    Parameters
    ----------
    image0, image1 : ndarray of shape (H, W) or (H, W, 3)
        Frames (uint8 or float in [0, 1]); color is converted to gray.
    alpha : float, default 0.02
        Smoothness weight alpha of [1]_, for intensities in [0, 1]
        (multiply by 255 to compare with values quoted for 8-bit images).
    num_iter : int, default 100
        Jacobi iterations per warp.
    gradient : {"forward", "central", "sobel", "scharr"}, default "central"
    num_levels : int, optional
        Pyramid levels; 1 gives the original single-scale method. Default: down
        to 16 pixels.
    num_warps : int, default 2
        Warps per level.

    Returns
    -------
    ndarray of shape (H, W, 2), float32

    References
    ----------
    .. [1] B. K. P. Horn and B. G. Schunck, "Determining Optical Flow",
       Artificial Intelligence 17, 1981.
    """
    i0, i1 = check_image_pair(image0, image1, min_size=4)
    check_positive(alpha, "alpha")
    check_gradient_method(gradient)
    if num_iter < 1:
        raise ValueError(f"num_iter must be >= 1; got {num_iter}")
    if num_levels is not None and num_levels < 1:
        raise ValueError(f"num_levels must be >= 1; got {num_levels}")
    if num_warps < 1:
        raise ValueError(f"num_warps must be >= 1; got {num_warps}")
    return coarse_to_fine(
        i0,
        i1,
        lambda a, b, f: _hs_level(a, b, f, alpha, num_iter, gradient),
        num_levels=num_levels,
        num_warps=num_warps,
    )
