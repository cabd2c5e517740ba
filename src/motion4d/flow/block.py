"""Dense block matching (SSD, SAD, NCC) with sub-pixel refinement."""

from __future__ import annotations

import numpy as np

from motion4d._validate import check_choice, check_image_pair

__all__ = ["BLOCK_METRICS", "flow_block_matching"]

BLOCK_METRICS = ("ssd", "sad", "ncc")


class _CostFn:
    """Window cost of matching image0 with image1 shifted by (dx, dy); lower is better.

    Shifts up to `radius` per axis: image1 is padded once by replicating its border,
    so a shifted image is a view of the padded one.
    """

    def __init__(
        self, i0: np.ndarray, i1: np.ndarray, metric: str, block_size: int, radius: int
    ) -> None:
        import cv2

        # float64: correlation peaks of smooth windows differ from 1 by less
        # than float32 resolves
        self.i0, self.metric, self.radius = i0.astype(np.float64), metric, radius
        self.padded = np.pad(i1.astype(np.float64), radius, mode="edge")
        ksize = (block_size, block_size)

        def box(a: np.ndarray) -> np.ndarray:
            return cv2.boxFilter(
                a, cv2.CV_64F, ksize, normalize=True, borderType=cv2.BORDER_REFLECT
            )

        self.box = box
        if metric == "ncc":
            a = self.i0
            self.mean0 = box(a)
            self.std0 = np.sqrt(np.maximum(box(a * a) - self.mean0**2, 0.0))

    def __call__(self, dx: int, dy: int) -> np.ndarray:
        # image1(x + dx, y + dy) with replicated borders
        h, w = self.i0.shape
        r = self.radius
        s = self.padded[r + dy : r + dy + h, r + dx : r + dx + w]
        if self.metric == "ssd":
            return self.box((self.i0 - s) ** 2)
        if self.metric == "sad":
            return self.box(np.abs(self.i0 - s))
        # window statistics of the shifted image itself (consistent at the borders)
        mean1 = self.box(s)
        std1 = np.sqrt(np.maximum(self.box(s * s) - mean1**2, 0.0))
        cov = self.box(self.i0 * s) - self.mean0 * mean1
        return -cov / (self.std0 * std1 + 1e-9)


def _parabola(cm: np.ndarray, c0: np.ndarray, cp: np.ndarray) -> np.ndarray:
    """Vertex offset of the parabola through (-1, cm), (0, c0), (1, cp), clipped to [-0.5, 0.5]."""
    den = cm - 2.0 * c0 + cp
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(den > 1e-12, 0.5 * (cm - cp) / den, 0.0)
    return np.clip(off, -0.5, 0.5)


def flow_block_matching(
    image0: np.ndarray,
    image1: np.ndarray,
    *,
    metric: str = "ssd",
    block_size: int = 9,
    search_radius: int = 7,
    subpixel: bool = True,
    points: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Dense block-matching flow: exhaustive search of the best window match.

    For every pixel of `image0`, the displacement (dx, dy) in
    ``[-search_radius, search_radius]^2`` whose `block_size` window in `image1`
    matches best under `metric`; costs for each displacement are computed for
    the whole image at once with box filters. Sub-pixel refinement fits a
    parabola through the cost at the best integer displacement and its two
    neighbours, separately in x and y.

    Parameters
    ----------
    image0, image1 : ndarray of shape (H, W) or (H, W, 3)
        Frames; color is converted to gray.
    metric : {"ssd", "sad", "ncc"}, default "ssd"
        Sum of squared or absolute differences, or normalised cross-correlation
        (invariant to affine brightness change within the window).
    block_size : int, default 9
        Odd window side, pixels.
    search_radius : int, default 7
        Largest displacement searched along each axis, pixels.
    subpixel : bool, default True
        Parabolic sub-pixel refinement.
    points : (ndarray, ndarray), optional
        Row and column indices of the pixels wanted: the flow only there, equal
        to the dense flow at those pixels (the window costs are the same
        whole-image box filters) and computed in one pass over the displacements
        instead of two.

    Returns
    -------
    ndarray of shape (H, W, 2), or (N, 2) for N `points`, float32

    Notes
    -----
    Ties keep the smallest displacement visited first, scanning outward from
    zero, so flat regions get zero motion rather than an arbitrary one.
    """
    i0, i1 = check_image_pair(image0, image1)
    check_choice(metric, BLOCK_METRICS, "metric")
    if block_size < 1 or block_size % 2 == 0:
        raise ValueError(f"block_size must be a positive odd integer; got {block_size}")
    if search_radius < 0:
        raise ValueError(f"search_radius must be >= 0; got {search_radius}")
    r = int(search_radius)
    full = _CostFn(i0, i1, metric, block_size, r)
    if points is None:
        cost, shape, kept = full, i0.shape, None
    else:
        rows, cols = np.broadcast_arrays(*(np.asarray(p, np.intp) for p in points))
        if rows.size and not (
            0 <= rows.min() <= rows.max() < i0.shape[0]
            and 0 <= cols.min() <= cols.max() < i0.shape[1]
        ):
            raise ValueError(f"points must lie inside the {i0.shape[1]}x{i0.shape[0]} image")
        shape, kept = rows.shape, {}

        def cost(dx: int, dy: int) -> np.ndarray:
            # sampled costs are few: keep them for the sub-pixel pass
            kept[dx, dy] = full(dx, dy)[rows, cols]
            return kept[dx, dy]

    shifts = sorted(
        ((dx, dy) for dy in range(-r, r + 1) for dx in range(-r, r + 1)),
        key=lambda d: (d[0] ** 2 + d[1] ** 2, d),
    )
    best = cost(0, 0)  # shifts[0] is (0, 0)
    best_dx = np.zeros(shape, np.int32)
    best_dy = np.zeros(shape, np.int32)
    for dx, dy in shifts[1:]:
        c = cost(dx, dy)
        better = c < best - 1e-12 * (1.0 + np.abs(best))
        best = np.where(better, c, best)
        best_dx[better] = dx
        best_dy[better] = dy
    u = best_dx.astype(np.float32)
    v = best_dy.astype(np.float32)
    if subpixel and r > 0:
        # second pass: costs of the four neighbours of each pixel's best displacement
        neigh = {k: np.full(shape, np.nan, np.float64) for k in ("xm", "xp", "ym", "yp")}
        for dx, dy in shifts:
            c = full(dx, dy) if kept is None else kept[dx, dy]
            for key, (ox, oy) in {"xm": (1, 0), "xp": (-1, 0), "ym": (0, 1), "yp": (0, -1)}.items():
                sel = (best_dx == dx + ox) & (best_dy == dy + oy)
                neigh[key][sel] = c[sel]
        ok_x = np.isfinite(neigh["xm"]) & np.isfinite(neigh["xp"])
        ok_y = np.isfinite(neigh["ym"]) & np.isfinite(neigh["yp"])
        u += np.where(ok_x, _parabola(neigh["xm"], best, neigh["xp"]), 0.0).astype(np.float32)
        v += np.where(ok_y, _parabola(neigh["ym"], best, neigh["yp"]), 0.0).astype(np.float32)
    return np.stack([u, v], axis=-1)
