"""Warping images by a flow field and resampling flow between pyramid levels."""

from __future__ import annotations

import numpy as np

from motion4d._validate import check_flow, check_image

__all__ = ["resize_flow", "warp_image"]


def warp_bilinear(
    image: np.ndarray, flow: np.ndarray, border: str
) -> tuple[np.ndarray, np.ndarray]:
    """Backward bilinear warp; returns the warped image and the in-bounds mask."""
    import cv2

    h, w = flow.shape[:2]
    xs = np.arange(w, dtype=np.float32)[None, :] + flow[..., 0]
    ys = np.arange(h, dtype=np.float32)[:, None] + flow[..., 1]
    mode = cv2.BORDER_REPLICATE if border == "replicate" else cv2.BORDER_CONSTANT
    out = cv2.remap(
        image, xs, ys, interpolation=cv2.INTER_LINEAR, borderMode=mode, borderValue=np.nan
    )
    inside = (xs >= 0) & (xs <= w - 1) & (ys >= 0) & (ys <= h - 1)
    return out, inside


def warp_image(
    image: np.ndarray, flow: np.ndarray, *, border: str = "replicate"
) -> tuple[np.ndarray, np.ndarray]:
    """Backward-warp `image` by `flow`: ``out(x) = image(x + flow(x))``.

    With `image` the second frame I1 and `flow` the flow from I0 to I1, the
    result is I1 brought into the geometry of I0 (the "warped" image of
    coarse-to-fine methods).

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3)
        The image to sample (uint8 or float).
    flow : ndarray of shape (H, W, 2)
        Sampling offsets (u, v) per output pixel; NaN gives NaN.
    border : {"replicate", "nan"}, default "replicate"
        Value of samples that fall outside the image: the nearest border pixel,
        or NaN.

    Returns
    -------
    warped : ndarray of the shape of `image`, float32
        Bilinear samples.
    inside : ndarray of shape (H, W), bool
        True where the sample point lies inside the image.
    """
    img = check_image(image, "image", min_size=1)
    f = check_flow(flow, shape=img.shape[:2])
    if border not in ("replicate", "nan"):
        raise ValueError(f"border must be 'replicate' or 'nan'; got {border!r}")
    nan = np.isnan(f).any(axis=2)
    out, inside = warp_bilinear(img, np.nan_to_num(f), border)
    out[nan] = np.nan
    return out, inside & ~nan


def resize_flow(flow: np.ndarray, height: int, width: int) -> np.ndarray:
    """Resize a flow field to (height, width), scaling the vectors with the size.

    Parameters
    ----------
    flow : ndarray of shape (h, w, 2)
    height, width : int
        Target size.

    Returns
    -------
    ndarray of shape (height, width, 2), float32
        Bilinearly resampled flow with u scaled by width / w and v by height / h
        (the input itself, as float32, when it has the size already).
    """
    import cv2

    f = check_flow(flow)
    h, w = f.shape[:2]
    if (h, w) == (int(height), int(width)):
        return f
    out = cv2.resize(f, (int(width), int(height)), interpolation=cv2.INTER_LINEAR)
    out[..., 0] *= width / w
    out[..., 1] *= height / h
    return out
