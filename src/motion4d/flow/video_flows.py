"""Flow along a video: consecutive-frame flows at a bounded size, and the backward flow.

`estimate_video_flows` runs a registered flow method between every pair of consecutive
frames (downsampled to at most `max_side` pixels, the flow upsampled back);
`backward_flow_from_forward` approximates the flow from frame t+1 back to t by forward
splatting, for the last frame of a video, which has no successor.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from motion4d._validate import check_flow
from motion4d.flow.methods import estimate_flow
from motion4d.io.image import fit_size, resize_images

__all__ = ["backward_flow_from_forward", "estimate_video_flows"]


def backward_flow_from_forward(flow: np.ndarray) -> np.ndarray:
    """Approximate flow from frame t+1 back to t by splatting ``-flow`` to ``x + flow``.

    Holes (disocclusions) take the value of the nearest splatted pixel.

    Parameters
    ----------
    flow : ndarray of shape (H, W, 2)

    Returns
    -------
    ndarray of shape (H, W, 2), float32
    """
    from scipy import ndimage

    f = check_flow(flow)
    h, w = f.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w]
    with np.errstate(invalid="ignore"):
        xd = np.rint(xs + f[..., 0])
        yd = np.rint(ys + f[..., 1])
    ok = np.isfinite(xd) & np.isfinite(yd) & (xd >= 0) & (xd < w) & (yd >= 0) & (yd < h)
    out = np.full((h, w, 2), np.nan, np.float32)
    out[yd[ok].astype(np.int64), xd[ok].astype(np.int64)] = -f[ok]
    hole = ~np.isfinite(out).all(axis=2)
    if hole.any() and not hole.all():
        _, (iy, ix) = ndimage.distance_transform_edt(hole, return_indices=True)
        out = out[iy, ix]
    return out


def estimate_video_flows(
    frames: np.ndarray,
    *,
    method: str | None = None,
    max_side: int | None = 320,
    progress: Callable[[Iterable], Iterable] | None = None,
) -> np.ndarray:
    """Dense flow between consecutive frames, estimated at most `max_side` pixels wide.

    Frames larger than `max_side` on their longer side are downsampled for the
    flow, which is upsampled (bilinear, vectors rescaled) back to the frame
    size: the segmentation needs the motion of regions, not sub-pixel detail,
    and the cost of the variational flow then stays bounded per frame.

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3), float in [0, 1]
        float32 or float16; converted one frame at a time.
    method : str, optional
        A key of `motion4d.flow.METHODS` (its default when None).
    max_side : int or None, default 320
    progress : callable, optional
        Wraps the iterable of frame pairs.

    Returns
    -------
    ndarray of shape (T-1, H, W, 2), float32
    """
    import cv2

    nt, h, w = np.shape(frames)[:3]
    hs, ws = fit_size(h, w, max_side)

    def small(t: int) -> np.ndarray:
        # one frame at a time: no float32 copy of the whole video (frames may be float16)
        return resize_images(np.asarray(frames[t : t + 1], np.float32), (hs, ws))[0]

    pairs: Iterable = range(nt - 1)
    if progress is not None:
        pairs = progress(pairs)
    out = np.empty((nt - 1, h, w, 2), np.float32)
    scale = np.array([w / ws, h / hs], np.float32)
    held = (-1, None)  # the last frame of the previous pair is the first of this one
    for t in pairs:
        first = held[1] if held[0] == t else small(t)
        held = (t + 1, small(t + 1))
        f = estimate_flow(first, held[1], method=method)
        if (hs, ws) != (h, w):
            f = cv2.resize(f, (w, h), interpolation=cv2.INTER_LINEAR) * scale
        out[t] = f
    return out
