"""Dense Lucas-Kanade flow with a Gaussian-weighted window."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from motion4d._validate import check_image_pair, check_positive
from motion4d.flow.gradients import check_gradient_method, gradients_xy
from motion4d.flow.pyramid import coarse_to_fine

__all__ = ["LucasKanadeFlow", "flow_lucas_kanade", "lucas_kanade"]


class LucasKanadeFlow(NamedTuple):
    """Result of `lucas_kanade`.

    Attributes
    ----------
    flow : ndarray of shape (H, W, 2), float32
    min_eigenvalue : ndarray of shape (H, W), float32
        Smaller eigenvalue of the windowed second-moment matrix at the final
        estimate: near 0 where the aperture problem leaves the flow undetermined
        (flat regions, straight edges), large at corners (Shi & Tomasi).
    """

    flow: np.ndarray
    min_eigenvalue: np.ndarray


def _structure(ix: np.ndarray, iy: np.ndarray, it: np.ndarray, sigma: float) -> tuple:
    import cv2

    def blur(a: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(a, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)

    return blur(ix * ix), blur(ix * iy), blur(iy * iy), blur(ix * it), blur(iy * it)


def _min_eigenvalue(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    return 0.5 * (a + c) - np.sqrt(0.25 * (a - c) ** 2 + b * b)


def _lk_increment(
    level0: np.ndarray, warped1: np.ndarray, sigma: float, gradient: str, eps: float
) -> np.ndarray:
    """Solve the windowed normal equations (M + eps I) d = -b at every pixel."""
    ix, iy = gradients_xy(0.5 * (level0 + warped1), gradient)
    a, b, c, p, q = _structure(ix, iy, warped1 - level0, sigma)
    a = a + eps
    c = c + eps
    det = a * c - b * b
    du = (-c * p + b * q) / det
    dv = (b * p - a * q) / det
    return np.dstack([du, dv]).astype(np.float32)


def lucas_kanade(
    image0: np.ndarray,
    image1: np.ndarray,
    *,
    sigma: float = 3.0,
    gradient: str = "central",
    num_levels: int | None = None,
    num_warps: int = 3,
    regularization: float = 1e-5,
) -> LucasKanadeFlow:
    """Dense Lucas-Kanade flow and its confidence map.

    At every pixel, solve the least-squares brightness-constancy system over
    a Gaussian window (Lucas & Kanade 1981),

    ``sum_w [Ix^2  IxIy; IxIy  Iy^2] d = -sum_w [Ix It; Iy It]``,

    coarse to fine with warping (Bouguet's pyramidal scheme, dense).

    Parameters
    ----------
    image0, image1 : ndarray of shape (H, W) or (H, W, 3)
        Frames (uint8 or float in [0, 1]); color is converted to gray.
    sigma : float, default 3.0
        Standard deviation of the Gaussian window, pixels.
    gradient : {"forward", "central", "sobel", "scharr"}, default "central"
        Spatial derivative filter.
    num_levels : int, optional
        Pyramid levels (1 = single scale); default: down to 16 pixels.
    num_warps : int, default 3
        Warping iterations per level.
    regularization : float, default 1e-5
        Tikhonov term added to the second-moment matrix so that flat regions
        get a small, finite flow instead of a singular system.

    Returns
    -------
    LucasKanadeFlow
        ``flow`` (H, W, 2) and ``min_eigenvalue`` (H, W).

    References
    ----------
    .. [1] B. D. Lucas and T. Kanade, "An Iterative Image Registration Technique
       with an Application to Stereo Vision", IJCAI 1981.
    .. [2] J. Shi and C. Tomasi, "Good Features to Track", CVPR 1994.
    """
    i0, i1 = check_image_pair(image0, image1, min_size=4)
    check_positive(sigma, "sigma")
    check_positive(regularization, "regularization", allow_zero=True)
    check_gradient_method(gradient)
    if num_levels is not None and num_levels < 1:
        raise ValueError(f"num_levels must be >= 1; got {num_levels}")
    if num_warps < 1:
        raise ValueError(f"num_warps must be >= 1; got {num_warps}")
    eps = max(regularization, 1e-12)
    flow = coarse_to_fine(
        i0,
        i1,
        lambda a, b, _f: _lk_increment(a, b, sigma, gradient, eps),
        num_levels=num_levels,
        num_warps=num_warps,
    )
    ix, iy = gradients_xy(i0, gradient)
    a, b, c, _, _ = _structure(ix, iy, np.zeros_like(ix), sigma)
    return LucasKanadeFlow(flow, _min_eigenvalue(a, b, c).astype(np.float32))


def flow_lucas_kanade(image0: np.ndarray, image1: np.ndarray, **options: object) -> np.ndarray:
    """Dense pyramidal Lucas-Kanade flow; `lucas_kanade` without the confidence map.

    Parameters
    ----------
    image0, image1 : ndarray of shape (H, W) or (H, W, 3)
    **options
        Keyword options of `lucas_kanade`.

    Returns
    -------
    ndarray of shape (H, W, 2), float32
    """
    return lucas_kanade(image0, image1, **options).flow
