"""Image and temporal gradients: forward difference, central, Sobel, Scharr."""

from __future__ import annotations

import numpy as np

from motion4d._validate import check_choice, check_image, check_image_pair

__all__ = ["GRADIENT_METHODS", "image_gradients", "spatiotemporal_gradients", "temporal_gradient"]

# 1-D derivative and smoothing kernels; each derivative kernel is normalised so
# that a unit ramp gives a gradient of exactly 1 per pixel.
_KERNELS: dict[str, tuple[np.ndarray, np.ndarray | None]] = {
    "forward": (np.array([0.0, -1.0, 1.0], np.float32), None),
    "central": (np.array([-0.5, 0.0, 0.5], np.float32), None),
    "sobel": (np.array([-0.5, 0.0, 0.5], np.float32), np.array([1, 2, 1], np.float32) / 4),
    "scharr": (np.array([-0.5, 0.0, 0.5], np.float32), np.array([3, 10, 3], np.float32) / 16),
}
GRADIENT_METHODS = tuple(_KERNELS)


def gradients_xy(image: np.ndarray, method: str) -> tuple[np.ndarray, np.ndarray]:
    """Derivatives (gx, gy) of a validated float image with the `method` kernels."""
    import cv2

    deriv, smooth = _KERNELS[method]
    ident = np.array([0.0, 1.0, 0.0], np.float32)
    smooth = ident if smooth is None else smooth
    border = cv2.BORDER_REPLICATE
    gx = cv2.sepFilter2D(image, cv2.CV_32F, deriv, smooth, borderType=border)
    gy = cv2.sepFilter2D(image, cv2.CV_32F, smooth, deriv, borderType=border)
    if method == "forward":  # no forward neighbour on the last row / column
        gx[:, -1] = 0.0
        gy[-1, :] = 0.0
    return gx, gy


def check_gradient_method(method: str) -> None:
    """Raise the `check_choice` ValueError unless `method` is one of `GRADIENT_METHODS`."""
    check_choice(method, GRADIENT_METHODS, "gradient method")


def image_gradients(image: np.ndarray, *, method: str = "central") -> tuple[np.ndarray, np.ndarray]:
    """Spatial derivatives of an image.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3)
        Color is converted to gray.
    method : {"forward", "central", "sobel", "scharr"}, default "central"
        ``forward``: I(x+1) - I(x) (zero on the last column / row);
        ``central``: (I(x+1) - I(x-1)) / 2; ``sobel`` and ``scharr``: central
        difference across, [1, 2, 1] / 4 or [3, 10, 3] / 16 smoothing along.
        All are scaled to intensity units per pixel; borders replicate.

    Returns
    -------
    ix, iy : ndarray of shape (H, W), float32
        Derivatives along x (columns) and y (rows).

    Examples
    --------
    >>> ramp = np.tile(np.arange(8, dtype=np.float32) / 10, (8, 1))
    >>> ix, iy = image_gradients(ramp)
    >>> float(ix[4, 4]), float(iy[4, 4])
    (0.1, 0.0)
    """
    check_gradient_method(method)
    return gradients_xy(check_image(image, gray=True), method)


def temporal_gradient(image0: np.ndarray, image1: np.ndarray) -> np.ndarray:
    """Temporal derivative ``It = I1 - I0`` of two gray frames (float32, (H, W))."""
    a, b = check_image_pair(image0, image1)
    return b - a


def spatiotemporal_gradients(
    image0: np.ndarray, image1: np.ndarray, *, method: str = "central"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ix, Iy and It of a frame pair for the brightness-constancy equation.

    The spatial derivatives are taken on the mean of the two frames (a
    symmetric estimate, as in Horn & Schunck 1981), ``It = I1 - I0``, so that
    ``Ix u + Iy v + It ~ 0`` for small motion.

    Parameters
    ----------
    image0, image1 : ndarray of shape (H, W) or (H, W, 3)
    method : {"forward", "central", "sobel", "scharr"}, default "central"

    Returns
    -------
    ix, iy, it : ndarray of shape (H, W), float32
    """
    check_gradient_method(method)
    a, b = check_image_pair(image0, image1)
    ix, iy = gradients_xy(0.5 * (a + b), method)
    return ix, iy, b - a
