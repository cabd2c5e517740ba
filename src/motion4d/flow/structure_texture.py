"""Structure-texture decomposition of images (ROF), the pre-processing of Sun et al."""

from __future__ import annotations

import numpy as np

from motion4d._validate import check_image, check_positive

__all__ = ["structure_texture"]


def structure_texture(
    image: np.ndarray, *, theta: float = 0.125, num_iter: int = 100, alpha: float = 0.95
) -> tuple[np.ndarray, np.ndarray]:
    """Split an image into a piecewise-smooth structure and an oscillating texture part.

    The structure is the ROF (total-variation) denoising of the image, computed by the
    projected gradient on the dual variable of Chambolle [1]_; the texture is
    ``image - alpha * structure``. Optical flow computed on the texture part is robust to
    shadows and illumination changes that the structure part carries ([2]_, Sec. 3).

    Parameters
    ----------
    image : ndarray of shape (H, W)
        Gray image (uint8 or float in [0, 1]).
    theta : float, default 0.125
        ROF fidelity parameter: the structure minimises
        ``TV(s) + |s - image|^2 / (2 theta)`` on the image rescaled to [-1, 1].
    num_iter : int, default 100
        Dual gradient iterations (step ``1 / (4 theta)``).
    alpha : float, default 0.95
        Weight of the structure removed from the image ([2]_ uses 0.95).

    Returns
    -------
    texture : ndarray of shape (H, W), float32
        ``image - alpha * structure`` (on the [-1, 1] scale of the input).
    structure : ndarray of shape (H, W), float32
        The ROF solution (same scale).

    Raises
    ------
    ValueError
        If `image` is not a gray image or a parameter is out of range.

    Notes
    -----
    The input is rescaled linearly to [-1, 1] first, as in [2]_. To decompose a frame pair
    for flow estimation, rescale both textures with the same affine map afterwards (the
    flow solver does so), otherwise brightness constancy between the frames breaks.

    References
    ----------
    .. [1] A. Chambolle, "An algorithm for total variation minimization and applications",
       J. Math. Imaging Vis. 20:89-97, 2004.
    .. [2] D. Sun, S. Roth and M. J. Black, "Secrets of optical flow estimation and their
       principles", CVPR 2010.

    Examples
    --------
    >>> img = np.tile(np.linspace(0, 1, 16, dtype=np.float32), (16, 1))
    >>> tex, struct = structure_texture(img, num_iter=10)
    >>> tex.shape, tex.dtype
    ((16, 16), dtype('float32'))
    """
    img = check_image(image, "image")
    if img.ndim != 2:
        raise ValueError(f"image must be gray with shape (H, W); got {img.shape}")
    check_positive(theta, "theta")
    if int(num_iter) != num_iter or num_iter < 0:
        raise ValueError(f"num_iter must be a non-negative integer; got {num_iter!r}")
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must be in [0, 1]; got {alpha!r}")
    scaled = rescale_range(img, -1.0, 1.0)
    return decompose_scaled(scaled, theta, int(num_iter), alpha)


def rescale_range(image: np.ndarray, low: float, high: float) -> np.ndarray:
    """Map the range of `image` linearly onto [low, high] (constant images map to low)."""
    lo, hi = float(image.min()), float(image.max())
    span = hi - lo if hi > lo else 1.0
    return ((image - lo) * ((high - low) / span) + low).astype(np.float32)


def decompose_scaled(
    scaled: np.ndarray, theta: float, num_iter: int, alpha: float
) -> tuple[np.ndarray, np.ndarray]:
    """Texture and structure of an image already scaled to [-1, 1] (trusted inputs)."""
    from motion4d.flow._variational_numba import _rof_dual

    structure = _rof_dual(np.ascontiguousarray(scaled, np.float32), theta, num_iter)
    texture = (scaled - np.float32(alpha) * structure).astype(np.float32)
    return texture, structure
