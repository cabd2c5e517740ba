"""Evidence that a layer moves and lives: the photometric test, births and persistence.

Two checks the video driver (`motion4d.segment.video.segment_video`) runs on the layers a
method found, whatever the method:

`static_regions`
    A moving layer must be seen to move in the images, not only in the flow. Optical flow
    fills textureless regions (a plain wall) from their surroundings, and compression
    noise gives a static camera's flow small random blobs; neither changes the image. Each
    connected region of a non-background layer is tested against the background's motion
    (a RANSAC homography fitted to the background's flow, the identity for a static
    camera): warped by it, the next frame reproduces the region to within the noise of the
    background itself when the region is static. This is the motion-detection test of
    background-compensated frame differencing (Irani & Anandan [1]_ detect moving objects
    as the regions the dominant motion does not register), applied region by region so a
    uniform object interior is judged with its edges.
`prune_layers`
    A layer is born only with support: one present in fewer than `min_frames` frames (with
    at least `min_area` of a frame each) is a flicker, and its pixels go to the layer that
    surrounds them (Wang & Adelson [2]_ drop layers of too little support in each frame;
    here the support is also counted over time).

References
----------
.. [1] M. Irani, P. Anandan, "A unified approach to moving object detection in 2D and 3D
   scenes", IEEE TPAMI 20(6), 1998.
.. [2] J. Y. A. Wang, E. H. Adelson, "Representing moving images with layers",
   IEEE Transactions on Image Processing 3(5), 1994.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from motion4d._validate import check_positive
from motion4d.segment.layer_naming import layer_counts
from motion4d.segment.motion_layers import predicted_flow

__all__ = ["background_motion", "prune_layers", "static_regions"]


def background_motion(
    flow: np.ndarray,
    background: np.ndarray,
    *,
    step: int = 8,
    threshold: float = 1.0,
    rng: int | np.random.Generator | None = 0,
) -> np.ndarray:
    """RANSAC homography of the background's flow (the camera motion), identity if none.

    Parameters
    ----------
    flow : ndarray of shape (H, W, 2)
    background : ndarray of shape (H, W), bool
        The background's pixels; samples are taken every `step` pixels on them.
    step : int, default 8
    threshold : float, default 1.0
        RANSAC inlier threshold (pixels).
    rng : int or numpy.random.Generator, optional

    Returns
    -------
    ndarray of shape (3, 3), float64
    """
    from motion4d.geometry import HomographyModel, ransac

    ys, xs = np.mgrid[0 : flow.shape[0] : step, 0 : flow.shape[1] : step]
    f = flow[ys, xs]
    ok = background[ys, xs] & np.isfinite(f).all(axis=-1)
    if ok.sum() < 8:
        return np.eye(3)
    src = np.stack([xs[ok], ys[ok]], axis=1).astype(np.float64)
    dst = src + f[ok].astype(np.float64)
    fit = ransac(src, dst, HomographyModel, threshold=threshold, rng=rng)
    return np.asarray(fit.model.matrix, np.float64) if fit else np.eye(3)


def _gray(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image, np.float32)
    return img.mean(axis=-1) if img.ndim == 3 else img


def static_regions(
    frames: np.ndarray,
    labels: np.ndarray,
    motion: np.ndarray,
    *,
    num_sigma: float = 3.0,
    max_changed: float = 0.02,
    rng: int | np.random.Generator | None = 0,
) -> np.ndarray:
    """Pixels of moving layers (label > 0) that the background's motion explains.

    For each frame t and its neighbour (t + 1, or t - 1 for the last frame) the
    background's motion H is fitted (`background_motion`) to ``motion[t]`` on label 0, the
    neighbour is warped by it, and r = |I_neighbour(H x) - I_t(x)| (grey levels). The
    background's residuals set the noise robustly: sigma = 1.4826 median(r) over label 0
    (the median absolute deviation about zero, which the background's own outliers,
    disocclusions and parallax, do not inflate), and a pixel changed when
    r > `num_sigma` sigma (Gaussian noise alone: 0.27 % of the pixels). A connected region
    of one moving label in which at most `max_changed` of the pixels changed shows nothing
    in the images that its motion made: it is static.

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3) or (T, H, W), float in [0, 1]
    labels : ndarray of shape (T, H, W), int
        0 = background, > 0 moving layers, -1 unlabelled.
    motion : ndarray of shape (T, H, W, 2)
        Flow from each frame to the next (the last frame: to the previous one).
    num_sigma : float, default 3.0
    max_changed : float, default 0.02
    rng : int or numpy.random.Generator, optional

    Returns
    -------
    ndarray of shape (T, H, W), bool
        True on the pixels of static regions.
    """
    lab = np.asarray(labels)
    if lab.ndim != 3 or motion.shape[:3] != lab.shape or frames.shape[:3] != lab.shape:
        raise ValueError(
            f"frames, labels and motion must share (T, H, W); got {frames.shape}, "
            f"{lab.shape}, {motion.shape}"
        )
    num_sigma = check_positive(num_sigma, "num_sigma")
    if not 0.0 <= max_changed < 1.0:
        raise ValueError(f"max_changed must be in [0, 1); got {max_changed}")
    nt, h, w = lab.shape
    out = np.zeros(lab.shape, bool)
    if nt < 2:
        return out
    gen = np.random.default_rng(rng)
    from motion4d.flow.warp import warp_image

    for t in range(nt):
        moving = lab[t] > 0
        background = lab[t] == 0
        if not moving.any() or background.sum() < 64:
            continue
        nb = t + 1 if t + 1 < nt else t - 1
        model = background_motion(motion[t], background, rng=gen)
        warped, inside = warp_image(_gray(frames[nb]), predicted_flow(model, h, w))
        r = np.abs(warped - _gray(frames[t]))
        ref = r[background & inside]
        if len(ref) < 64:
            continue
        # floor: one grey level of 8-bit video (a noiseless static background has sigma 0)
        tau = max(num_sigma * 1.4826 * float(np.median(ref)), 1.0 / 255.0)
        changed = (r > tau) & inside
        limit = max_changed
        for k in np.unique(lab[t][moving]):
            comp, count = ndimage.label(lab[t] == k)
            if not count:
                continue
            idx = comp.ravel()
            size = np.bincount(idx, minlength=count + 1)
            hits = np.bincount(idx, weights=changed.ravel(), minlength=count + 1)
            static = hits[1:] <= limit * size[1:]
            if static.any():
                out[t] |= np.isin(comp, 1 + np.flatnonzero(static))
    return out


def prune_layers(labels: np.ndarray, *, min_frames: int = 3, min_area: float = 0.001) -> np.ndarray:
    """Absorb the layers without support over time into the layers around them.

    A layer counts as present in a frame where it holds at least `min_area` of the
    frame's pixels; one present in fewer than ``min(min_frames, T)`` frames is not born,
    and in the frames where a layer is below `min_area` its few pixels are noise too.
    Absorbed pixels take the label of the nearest pixel of a kept layer (the layer that
    surrounds them), or -1 where no layer is kept.

    Parameters
    ----------
    labels : ndarray of shape (T, H, W), int
        Layer ids consistent over time (-1 = unlabelled).
    min_frames : int, default 3
    min_area : float, default 0.001

    Returns
    -------
    ndarray of shape (T, H, W), int32
        The same ids, the pruned layers replaced.
    """
    lab = np.asarray(labels, np.int32)
    if lab.ndim != 3:
        raise ValueError(f"labels must have shape (T, H, W); got {lab.shape}")
    if min_frames < 1:
        raise ValueError(f"min_frames must be >= 1; got {min_frames}")
    if not 0.0 <= min_area < 1.0:
        raise ValueError(f"min_area must be in [0, 1); got {min_area}")
    nt = len(lab)
    counts = layer_counts(lab)
    ids = np.flatnonzero(counts.sum(axis=0))
    if len(ids) == 0:
        return lab.copy()
    area = counts[:, ids] / float(lab.shape[1] * lab.shape[2])  # (T, K) fractions
    present = area >= min_area
    alive = present.sum(axis=0) >= min(int(min_frames), nt)
    out = lab.copy()
    for t in range(nt):
        keep = ids[alive & present[t]]
        drop = (lab[t] >= 0) & ~np.isin(lab[t], keep)
        if not drop.any():
            continue
        if not (~drop & (lab[t] >= 0)).any():
            out[t][drop] = -1
            continue
        _, (iy, ix) = ndimage.distance_transform_edt(drop | (lab[t] < 0), return_indices=True)
        filled = lab[t][iy, ix]
        out[t][drop] = filled[drop]
    return out
