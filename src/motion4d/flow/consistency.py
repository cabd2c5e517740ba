"""Forward-backward consistency check and occlusion masks."""

from __future__ import annotations

import numpy as np

from motion4d._validate import check_flow, check_positive
from motion4d.flow.warp import warp_bilinear

__all__ = ["forward_backward_error", "occlusion_mask"]


def _backward_at_target(
    forward: np.ndarray, backward: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validated forward flow, backward flow sampled at x + w_f(x), and in-bounds mask."""
    fw = check_flow(forward, "forward")
    bw = check_flow(backward, "backward", shape=fw.shape[:2])
    bw_at, inside = warp_bilinear(np.ascontiguousarray(bw), np.nan_to_num(fw), "replicate")
    return fw, bw_at, inside


def forward_backward_error(forward: np.ndarray, backward: np.ndarray) -> np.ndarray:
    """Length of ``w_f(x) + w_b(x + w_f(x))`` per pixel (0 for consistent flow).

    Parameters
    ----------
    forward : ndarray of shape (H, W, 2)
        Flow from frame t to t+1.
    backward : ndarray of shape (H, W, 2)
        Flow from frame t+1 to t.

    Returns
    -------
    ndarray of shape (H, W), float32
        NaN where `x + w_f(x)` leaves the image.
    """
    fw, bw_at, inside = _backward_at_target(forward, backward)
    err = np.linalg.norm(fw + bw_at, axis=2)
    err[~inside] = np.nan
    return err.astype(np.float32)


def occlusion_mask(
    forward: np.ndarray, backward: np.ndarray, *, alpha1: float = 0.01, alpha2: float = 0.5
) -> np.ndarray:
    """Occlusion mask from the forward-backward check of Sundaram, Brox & Keutzer (ECCV 2010).

    A pixel is occluded (or mis-estimated) when

    ``|w_f + w_b'|^2 > alpha1 (|w_f|^2 + |w_b'|^2) + alpha2``,

    with ``w_b' = w_b(x + w_f(x))``, or when ``x + w_f(x)`` leaves the image.

    Parameters
    ----------
    forward, backward : ndarray of shape (H, W, 2)
        Flows t -> t+1 and t+1 -> t.
    alpha1 : float, default 0.01
        Tolerance relative to the squared flow magnitudes.
    alpha2 : float, default 0.5
        Absolute tolerance, squared pixels.

    Returns
    -------
    ndarray of shape (H, W), bool
        True where the pixel of frame t is considered occluded in t+1.

    References
    ----------
    .. [1] N. Sundaram, T. Brox and K. Keutzer, "Dense Point Trajectories by
       GPU-Accelerated Large Displacement Optical Flow", ECCV 2010.
    """
    check_positive(alpha1, "alpha1", allow_zero=True)
    check_positive(alpha2, "alpha2", allow_zero=True)
    fw, bw_at, inside = _backward_at_target(forward, backward)
    lhs = ((fw + bw_at) ** 2).sum(axis=2)
    rhs = alpha1 * ((fw**2).sum(axis=2) + (bw_at**2).sum(axis=2)) + alpha2
    bad = ~(lhs <= rhs)  # NaN counts as occluded
    return bad | ~inside
