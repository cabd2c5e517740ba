"""Corner detection: Shi-Tomasi and Harris responses, non-maximum suppression, sub-pixel refinement.

Both responses come from the second-moment (structure) matrix of the image
gradients summed over a ``block_size x block_size`` window,

``G = sum_w [[Ix^2, Ix Iy], [Ix Iy, Iy^2]]``.

Shi and Tomasi [1]_ keep the points whose smaller eigenvalue ``lambda_min(G)``
is large (the criterion that makes the KLT tracking equations well
conditioned); Harris and Stephens [2]_ use ``det G - k (trace G)^2``. Corners
are the local maxima of the response above ``quality_level`` times its
maximum, taken strongest first while keeping ``min_distance`` pixels between
them, and refined to sub-pixel accuracy by fitting a quadratic to the response
around each maximum.

References
----------
.. [1] J. Shi and C. Tomasi, "Good Features to Track", CVPR 1994.
.. [2] C. Harris and M. Stephens, "A Combined Corner and Edge Detector",
   Alvey Vision Conference 1988.
"""

from __future__ import annotations

import numba
import numpy as np

from motion4d._validate import check_choice, check_image, check_int, check_positive

__all__ = [
    "CORNER_METHODS",
    "detect_corners",
    "harris_response",
    "min_eigenvalue_response",
    "non_max_suppression",
    "refine_corners",
    "structure_tensor",
]

CORNER_METHODS = ("shi-tomasi", "harris")


def _gradients(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """3 x 3 Sobel derivatives scaled to intensity per pixel (reflect border)."""
    import cv2

    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT_101)
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT_101)
    return gx, gy


def _check_block_size(block_size: int) -> int:
    if int(block_size) != block_size or block_size < 1 or block_size % 2 == 0:
        raise ValueError(f"block_size must be an odd integer >= 1; got {block_size!r}")
    return int(block_size)


def structure_tensor(
    image: np.ndarray, *, block_size: int = 3
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Entries of the second-moment matrix summed over a square window.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3)
        Image (uint8 or float in [0, 1]); colour is converted to gray.
    block_size : int, default 3
        Odd side of the summation window.

    Returns
    -------
    gxx, gxy, gyy : ndarray of shape (H, W), float32
        Window means of ``Ix^2``, ``Ix Iy`` and ``Iy^2`` (Sobel gradients).
    """
    img = check_image(image, "image", gray=True)
    return structure_components(img, _check_block_size(block_size))


def structure_components(
    img: np.ndarray, block_size: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Structure-tensor components (gxx, gxy, gyy) of a gray image, box window."""
    import cv2

    gx, gy = _gradients(img)
    k = (block_size, block_size)
    border = cv2.BORDER_REFLECT_101
    gxx = cv2.boxFilter(gx * gx, cv2.CV_32F, k, normalize=True, borderType=border)
    gxy = cv2.boxFilter(gx * gy, cv2.CV_32F, k, normalize=True, borderType=border)
    gyy = cv2.boxFilter(gy * gy, cv2.CV_32F, k, normalize=True, borderType=border)
    return gxx, gxy, gyy


def min_eigenvalue(gxx: np.ndarray, gxy: np.ndarray, gyy: np.ndarray) -> np.ndarray:
    """Smaller eigenvalue of the 2 x 2 structure tensors (Shi-Tomasi response), clipped at 0."""
    half_trace = 0.5 * (gxx + gyy)
    disc = np.sqrt(np.maximum(0.25 * (gxx - gyy) ** 2 + gxy * gxy, 0.0))
    return np.maximum(half_trace - disc, 0.0).astype(np.float32)


def min_eigenvalue_response(image: np.ndarray, *, block_size: int = 3) -> np.ndarray:
    """Shi-Tomasi response: the smaller eigenvalue of the structure matrix [1]_.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3)
        Image (uint8 or float in [0, 1]).
    block_size : int, default 3
        Odd side of the window over which the gradient products are averaged.

    Returns
    -------
    ndarray of shape (H, W), float32
        ``lambda_min`` of the window-averaged matrix, >= 0.
    """
    return min_eigenvalue(*structure_tensor(image, block_size=block_size))


def harris_response(image: np.ndarray, *, block_size: int = 3, k: float = 0.04) -> np.ndarray:
    """Harris-Stephens corner response ``det G - k (trace G)^2`` [2]_.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3)
        Image (uint8 or float in [0, 1]).
    block_size : int, default 3
        Odd side of the averaging window.
    k : float, default 0.04
        The Harris sensitivity constant ``kappa``.

    Returns
    -------
    ndarray of shape (H, W), float32
        Positive at corners, negative along edges, near zero in flat regions.
    """
    check_positive(k, "k")
    gxx, gxy, gyy = structure_tensor(image, block_size=block_size)
    return (gxx * gyy - gxy * gxy - np.float32(k) * (gxx + gyy) ** 2).astype(np.float32)


def non_max_suppression(
    response: np.ndarray, *, radius: int = 1, threshold: float | None = None
) -> np.ndarray:
    """Pixels that are the maximum of their ``(2 radius + 1)^2`` neighbourhood.

    Parameters
    ----------
    response : ndarray of shape (H, W)
        Corner response.
    radius : int, default 1
        Half side of the neighbourhood.
    threshold : float, optional
        Keep only maxima strictly above it (default: strictly above 0).

    Returns
    -------
    ndarray of shape (K, 2), int64
        (x, y) coordinates of the maxima, in raster order.
    """
    import cv2

    resp = np.asarray(response, dtype=np.float32)
    if resp.ndim != 2:
        raise ValueError(f"response must have shape (H, W); got {resp.shape}")
    r = check_int(radius, "radius", minimum=0)
    dil = cv2.dilate(resp, np.ones((2 * r + 1, 2 * r + 1), np.uint8)) if r else resp
    thr = 0.0 if threshold is None else float(threshold)
    ys, xs = np.nonzero((resp >= dil) & (resp > thr))
    return np.stack([xs, ys], axis=1).astype(np.int64)


@numba.njit(cache=True)
def _enforce_min_distance(
    xs: np.ndarray,
    ys: np.ndarray,
    width: int,
    height: int,
    min_distance: float,
    max_count: int,
    occupied_x: np.ndarray,
    occupied_y: np.ndarray,
) -> np.ndarray:  # pragma: no cover - compiled
    """Greedy selection (candidates sorted strongest first) on a bucket grid."""
    cell = max(min_distance, 1.0)
    gw = int(width / cell) + 1
    gh = int(height / cell) + 1
    cap = 8
    grid = np.full((gh, gw, cap), -1, np.int64)
    counts = np.zeros((gh, gw), np.int64)
    px = np.empty(len(xs) + len(occupied_x), np.float64)
    py = np.empty(len(xs) + len(occupied_x), np.float64)
    d2 = min_distance * min_distance
    n = 0
    for i in range(len(occupied_x)):
        cx = int(occupied_x[i] / cell)
        cy = int(occupied_y[i] / cell)
        if cx < 0 or cy < 0 or cx >= gw or cy >= gh or counts[cy, cx] >= cap:
            continue
        px[n] = occupied_x[i]
        py[n] = occupied_y[i]
        grid[cy, cx, counts[cy, cx]] = n
        counts[cy, cx] += 1
        n += 1
    keep = np.zeros(len(xs), np.bool_)
    taken = 0
    for i in range(len(xs)):
        if taken >= max_count:
            break
        x = xs[i]
        y = ys[i]
        cx = int(x / cell)
        cy = int(y / cell)
        ok = True
        for gy in range(max(cy - 1, 0), min(cy + 2, gh)):
            for gx in range(max(cx - 1, 0), min(cx + 2, gw)):
                for k in range(counts[gy, gx]):
                    j = grid[gy, gx, k]
                    dx = px[j] - x
                    dy = py[j] - y
                    if dx * dx + dy * dy < d2:
                        ok = False
                        break
                if not ok:
                    break
            if not ok:
                break
        if not ok:
            continue
        keep[i] = True
        taken += 1
        px[n] = x
        py[n] = y
        if counts[cy, cx] < cap:
            grid[cy, cx, counts[cy, cx]] = n
            counts[cy, cx] += 1
        n += 1
    return keep


def refine_corners(response: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Sub-pixel corner positions from a quadratic fit to the 3 x 3 response patch.

    The response around an integer maximum is approximated by its second-order
    Taylor expansion (central differences); the stationary point of that
    quadratic is the refined corner. Offsets larger than half a pixel (a
    saddle or a flat top) leave the corner at its integer position.

    Parameters
    ----------
    response : ndarray of shape (H, W)
        Corner response.
    corners : ndarray of shape (N, 2)
        Integer (x, y) maxima, e.g. from `non_max_suppression`.

    Returns
    -------
    ndarray of shape (N, 2), float32
        Refined (x, y).
    """
    resp = np.asarray(response, dtype=np.float64)
    pts = np.asarray(corners)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"corners must have shape (N, 2); got {pts.shape}")
    h, w = resp.shape
    x = np.round(pts[:, 0]).astype(np.int64)
    y = np.round(pts[:, 1]).astype(np.int64)
    out = pts.astype(np.float64).copy()
    inner = (x > 0) & (x < w - 1) & (y > 0) & (y < h - 1)
    xi, yi = x[inner], y[inner]
    c = resp[yi, xi]
    dx = 0.5 * (resp[yi, xi + 1] - resp[yi, xi - 1])
    dy = 0.5 * (resp[yi + 1, xi] - resp[yi - 1, xi])
    dxx = resp[yi, xi + 1] - 2 * c + resp[yi, xi - 1]
    dyy = resp[yi + 1, xi] - 2 * c + resp[yi - 1, xi]
    dxy = 0.25 * (
        resp[yi + 1, xi + 1] - resp[yi + 1, xi - 1] - resp[yi - 1, xi + 1] + resp[yi - 1, xi - 1]
    )
    det = dxx * dyy - dxy * dxy
    with np.errstate(divide="ignore", invalid="ignore"):
        ox = -(dyy * dx - dxy * dy) / det
        oy = -(dxx * dy - dxy * dx) / det
    good = (det > 0) & (dxx < 0) & (np.abs(ox) <= 0.5) & (np.abs(oy) <= 0.5)
    ox = np.where(good, ox, 0.0)
    oy = np.where(good, oy, 0.0)
    out[inner, 0] = xi + ox
    out[inner, 1] = yi + oy
    return out.astype(np.float32)


def detect_corners(
    image: np.ndarray,
    *,
    max_corners: int = 1000,
    quality_level: float = 0.01,
    min_distance: float = 7.0,
    block_size: int = 3,
    method: str = "shi-tomasi",
    harris_k: float = 0.04,
    mask: np.ndarray | None = None,
    existing: np.ndarray | None = None,
    border: int = 0,
    subpixel: bool = True,
) -> np.ndarray:
    """Detect "good features to track" (Shi & Tomasi [1]_) or Harris corners [2]_.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3)
        Image (uint8 or float in [0, 1]).
    max_corners : int, default 1000
        Most corners returned (strongest first).
    quality_level : float, default 0.01
        Corners need a response above `quality_level` times the largest response
        inside the searched region (`mask` and `border`).
    min_distance : float, default 7
        Smallest distance in pixels between two returned corners (and between a
        corner and any point of `existing`).
    block_size : int, default 3
        Odd side of the structure-matrix window.
    method : {"shi-tomasi", "harris"}, default "shi-tomasi"
        Response function.
    harris_k : float, default 0.04
        Harris constant (``method="harris"`` only).
    mask : ndarray of shape (H, W), bool, optional
        Detect only where True.
    existing : ndarray of shape (M, 2), optional
        Points already tracked; new corners keep `min_distance` from them (and the
        quality threshold is taken outside the disks of radius `min_distance`
        around them).
    border : int, default 0
        Ignore this many pixels along the image border.
    subpixel : bool, default True
        Refine positions with `refine_corners`.

    Returns
    -------
    ndarray of shape (N, 2), float32
        (x, y) corner positions sorted by decreasing response.

    Examples
    --------
    >>> img = np.zeros((32, 32), np.float32)
    >>> img[8:24, 8:24] = 1.0
    >>> detect_corners(img, min_distance=4).shape[0]
    4
    """
    img = check_image(image, "image", gray=True)
    check_choice(method, CORNER_METHODS, "corner method")
    max_corners = check_int(max_corners, "max_corners", minimum=0)
    if not 0.0 < float(quality_level) < 1.0:
        raise ValueError(f"quality_level must be in (0, 1); got {quality_level!r}")
    check_positive(min_distance, "min_distance", allow_zero=True)
    bs = _check_block_size(block_size)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != img.shape:
            raise ValueError(f"mask must have shape {img.shape}; got {mask.shape}")
    if existing is None:
        existing = np.zeros((0, 2))
    existing = np.asarray(existing, dtype=np.float64).reshape(-1, 2)
    return detect_validated(
        img,
        int(max_corners),
        float(quality_level),
        float(min_distance),
        bs,
        method,
        float(harris_k),
        mask,
        existing,
        int(border),
        bool(subpixel),
    )


def detect_validated(
    img: np.ndarray,
    max_corners: int,
    quality_level: float,
    min_distance: float,
    block_size: int,
    method: str,
    harris_k: float,
    mask: np.ndarray | None,
    existing: np.ndarray,
    border: int,
    subpixel: bool,
) -> np.ndarray:
    """`detect_corners` on inputs already validated (the trackers' per-frame call).

    Parameters are those of `detect_corners`, positional, in its order; `existing` holds the
    (M, 2) points already tracked (no new corner closer than `min_distance` to them) and
    `border` the margin kept free of corners. Returns the (N, 2) corners, float32.
    """
    if len(existing) and min_distance > 0:
        import cv2

        free = (
            np.full(img.shape, 255, np.uint8)
            if mask is None
            else (np.asarray(mask, bool).astype(np.uint8) * 255)
        )
        r = int(np.ceil(min_distance))
        for x, y in np.round(existing).astype(np.int64):
            cv2.circle(free, (int(x), int(y)), r, 0, -1)
        mask = free > 0
    gxx, gxy, gyy = structure_components(img, block_size)
    if method == "shi-tomasi":
        resp = min_eigenvalue(gxx, gxy, gyy)
    else:
        resp = (gxx * gyy - gxy * gxy - np.float32(harris_k) * (gxx + gyy) ** 2).astype(np.float32)
    b = max(border, 1)
    valid = resp.copy()
    if mask is not None:
        valid[~mask.astype(bool)] = 0.0
    valid[:b] = 0.0
    valid[-b:] = 0.0
    valid[:, :b] = 0.0
    valid[:, -b:] = 0.0
    # the quality threshold is relative to the best response where corners may be found
    peak = float(valid.max()) if valid.size else 0.0
    if max_corners == 0 or peak <= 0.0:
        return np.zeros((0, 2), np.float32)
    cand = non_max_suppression(valid, radius=1, threshold=quality_level * peak)
    if len(cand) == 0:
        return np.zeros((0, 2), np.float32)
    order = np.argsort(-valid[cand[:, 1], cand[:, 0]], kind="stable")
    cand = cand[order]
    keep = _enforce_min_distance(
        cand[:, 0].astype(np.float64),
        cand[:, 1].astype(np.float64),
        img.shape[1],
        img.shape[0],
        min_distance,
        max_corners,
        existing[:, 0].copy(),
        existing[:, 1].copy(),
    )
    cand = cand[keep]
    if subpixel:
        return refine_corners(resp, cand)
    return cand.astype(np.float32)
