"""Disparity evaluation: bad-pixel rates, end-point error and derived non-occlusion masks.

The bad-pixel rate of Scharstein and Szeliski [1]_ is the percentage of evaluated pixels
whose disparity is off by more than a threshold; pixels without an estimate (non-finite)
count as bad.

References
----------
.. [1] D. Scharstein and R. Szeliski, "A Taxonomy and Evaluation of Dense Two-Frame
   Stereo Correspondence Algorithms", IJCV 47(1/2/3):7-42, 2002.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["DisparityErrors", "disparity_errors", "nonoccluded_mask"]


def _check_map(arr: object, name: str) -> np.ndarray:
    a = np.asarray(arr)
    if a.ndim != 2 or a.size == 0 or not np.issubdtype(a.dtype, np.number):
        raise ValueError(f"{name} must be a numeric (H, W) disparity map; got shape {a.shape}")
    return a.astype(np.float64)


def nonoccluded_mask(gt_left: np.ndarray, gt_right: np.ndarray | None = None) -> np.ndarray:
    """Left pixels with known GT that are visible in the right image.

    With a right-view GT, a left-right cross-check (|d_L - d_R(x - d_L)| <= 1); with the
    left GT only, a z-buffer: every known left pixel is forward-warped to column
    round(x - d), and a pixel is non-occluded if its d is at least the largest disparity
    landing on its column minus 0.5. Unknown GT is 0 or non-finite.

    Parameters
    ----------
    gt_left : ndarray of shape (H, W)
        Left-view GT disparity in pixels.
    gt_right : ndarray of shape (H, W) or None
        Right-view GT disparity, if there is one.

    Returns
    -------
    ndarray of shape (H, W), bool
    """
    dl = _check_map(gt_left, "gt_left")
    h, w = dl.shape
    known = np.isfinite(dl) & (dl > 0)
    ys, xs = np.nonzero(known)
    xr = np.rint(xs - dl[ys, xs]).astype(np.int64)
    inside = (xr >= 0) & (xr < w)
    mask = np.zeros((h, w), dtype=bool)
    if gt_right is not None:
        dr = _check_map(gt_right, "gt_right")
        if dr.shape != dl.shape:
            raise ValueError(f"gt_right must have the shape of gt_left {dl.shape}; got {dr.shape}")
        ys, xs, xr = ys[inside], xs[inside], xr[inside]
        d_r = dr[ys, xr]
        ok = np.isfinite(d_r) & (d_r > 0) & (np.abs(dl[ys, xs] - d_r) <= 1.0)
        mask[ys[ok], xs[ok]] = True
        return mask
    ys, xs, xr = ys[inside], xs[inside], xr[inside]
    zbuf = np.full((h, w), -np.inf)
    np.maximum.at(zbuf, (ys, xr), dl[ys, xs])
    ok = dl[ys, xs] >= zbuf[ys, xr] - 0.5
    mask[ys[ok], xs[ok]] = True
    return mask


@dataclass(frozen=True)
class DisparityErrors:
    """Errors of a disparity map on a set of evaluated pixels.

    Parameters
    ----------
    bad : dict of float to float
        Bad-pixel rate in percent per threshold (pixels).
    epe : float
        Mean absolute error over the evaluated pixels that have an estimate.
    coverage : float
        Percentage of evaluated pixels with a finite estimate.
    num_pixels : int
        Number of evaluated pixels.
    """

    bad: dict[float, float] = field(default_factory=dict)
    epe: float = float("nan")
    coverage: float = 0.0
    num_pixels: int = 0

    def as_dict(self) -> dict[str, float]:
        """Flat dict for JSON: ``bad_1.0``, ``epe``, ``coverage``, ``num_pixels``."""
        out = {f"bad_{t:g}": v for t, v in self.bad.items()}
        out.update(epe=self.epe, coverage=self.coverage, num_pixels=float(self.num_pixels))
        return out


def disparity_errors(
    pred: np.ndarray,
    gt: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    thresholds: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0),
) -> DisparityErrors:
    """Bad-pixel rates and end-point error of `pred` against `gt` on `mask` [1]_.

    Parameters
    ----------
    pred : ndarray of shape (H, W)
        Estimated disparity (non-finite = no estimate, counted as bad).
    gt : ndarray of shape (H, W)
        GT disparity; 0 or non-finite = unknown, left out.
    mask : ndarray of shape (H, W), bool, or None
        Pixels to evaluate (for example `nonoccluded_mask`), intersected with known GT.
    thresholds : tuple of float, default (0.5, 1.0, 2.0, 4.0)
        Error thresholds delta in pixels.

    Returns
    -------
    DisparityErrors

    Raises
    ------
    ValueError
        On shape mismatches or when no pixel is evaluated.
    """
    p = _check_map(pred, "pred")
    g = _check_map(gt, "gt")
    if p.shape != g.shape:
        raise ValueError(f"pred must have the shape of gt {g.shape}; got {p.shape}")
    sel = np.isfinite(g) & (g > 0)
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != g.shape:
            raise ValueError(f"mask must have the shape of gt {g.shape}; got {m.shape}")
        sel &= m
    n = int(sel.sum())
    if n == 0:
        raise ValueError("no pixel to evaluate: the GT is unknown everywhere on the mask")
    err = np.abs(p[sel] - g[sel])
    has = np.isfinite(err)
    bad = {float(t): float(100.0 * np.mean(~has | (np.where(has, err, 0) > t))) for t in thresholds}
    epe = float(err[has].mean()) if has.any() else float("nan")
    return DisparityErrors(bad, epe, float(100.0 * has.mean()), n)
