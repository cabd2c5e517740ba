"""Image pyramids and the generic coarse-to-fine driver with warping."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from motion4d.flow.warp import resize_flow, warp_bilinear

__all__ = ["build_pyramid", "coarse_to_fine", "pyramid_sizes"]


def pyramid_sizes(
    height: int,
    width: int,
    *,
    scale: float = 0.5,
    min_size: int = 16,
    num_levels: int | None = None,
) -> list[tuple[int, int]]:
    """Sizes of the pyramid levels, finest first.

    Levels shrink by `scale` until the smaller side would drop below
    `min_size` or `num_levels` levels exist.
    """
    if not 0.0 < scale < 1.0:
        raise ValueError(f"scale must be in (0, 1); got {scale}")
    sizes = [(height, width)]
    while num_levels is None or len(sizes) < num_levels:
        k = len(sizes)
        h, w = round(height * scale**k), round(width * scale**k)
        if min(h, w) < min_size:
            break
        sizes.append((h, w))
    return sizes


def build_pyramid(
    image: np.ndarray, sizes: list[tuple[int, int]], *, scale: float = 0.5
) -> list[np.ndarray]:
    """Gaussian pyramid of `image` at the given sizes (finest first).

    Each level is the full-resolution image blurred with sigma
    ``1 / sqrt(2 * scale)`` per halving-equivalent (anti-aliasing, as in
    Sun et al. 2010) and resampled bilinearly from the level above.
    """
    import cv2

    levels = [image.astype(np.float32, copy=False)]
    sigma = 1.0 / np.sqrt(2.0 * scale)
    for h, w in sizes[1:]:
        prev = levels[-1]
        blurred = cv2.GaussianBlur(prev, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
        levels.append(cv2.resize(blurred, (w, h), interpolation=cv2.INTER_LINEAR))
    return levels


def coarse_to_fine(
    image0: np.ndarray,
    image1: np.ndarray,
    solver: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
    *,
    scale: float = 0.5,
    min_size: int = 16,
    num_levels: int | None = None,
    num_warps: int = 1,
    init: np.ndarray | None = None,
) -> np.ndarray:
    """Coarse-to-fine estimation with warping around any incremental solver.

    At each level, coarsest first: upsample and rescale the flow from the level
    below, warp the second image towards the first with it, solve for the
    increment with ``solver(image0, warped1, flow) -> increment``, add it; repeat
    `num_warps` times per level.

    Parameters
    ----------
    image0, image1 : ndarray of shape (H, W), float32
        Validated frames.
    solver : callable
        ``solver(level0, warped1, flow)`` returns the (H, W, 2) flow increment
        for the level; `flow` is the current estimate (some solvers regularise
        the total flow, not only the increment).
    scale, min_size, num_levels
        Pyramid shape (see `pyramid_sizes`).
    num_warps : int, default 1
        Warping iterations per level.
    init : ndarray of shape (H, W, 2), optional
        Initial flow at full resolution.

    Returns
    -------
    ndarray of shape (H, W, 2), float32
    """
    sizes = pyramid_sizes(*image0.shape[:2], scale=scale, min_size=min_size, num_levels=num_levels)
    pyr0 = build_pyramid(image0, sizes, scale=scale)
    pyr1 = build_pyramid(image1, sizes, scale=scale)
    h, w = sizes[-1]
    if init is None:
        flow = np.zeros((h, w, 2), np.float32)
    else:
        flow = resize_flow(init, h, w)
    for level in range(len(sizes) - 1, -1, -1):
        h, w = sizes[level]
        if flow.shape[:2] != (h, w):
            flow = resize_flow(flow, h, w)
        for _ in range(num_warps):
            warped, _inside = warp_bilinear(pyr1[level], flow, "replicate")
            flow = flow + solver(pyr0[level], warped, flow)
    return flow.astype(np.float32, copy=False)
