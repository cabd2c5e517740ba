"""Keyframe selection from a video for SfM: parallax from motion4d tracks, sharpness, no duplicates.

A video has far more frames than SfM needs, many of them near-duplicates (the
camera barely moved) or motion-blurred. `select_frames` tracks KLT features
through the whole video (`motion4d.track.track_klt`) and walks it greedily, as
keyframe-based visual odometry does [1]_: a frame becomes the next keyframe
candidate once the median displacement of the features tracked since the last
keyframe reaches `min_parallax` pixels, or once fewer than `min_overlap` of the
features visible at the last keyframe are still tracked (so that consecutive
keyframes always share enough correspondences). Among the candidates of a short
window (the frames before the overlap runs out) the sharpest frame is kept,
sharpness being the variance of the Laplacian [2]_. Frames closer than
`min_parallax` to a keyframe are never selected: those are the near-duplicates.

References
----------
.. [1] T. Qin, P. Li, S. Shen, "VINS-Mono: A Robust and Versatile Monocular
   Visual-Inertial State Estimator", IEEE T-RO 34(4), 2018 (keyframes by average
   feature parallax and by the number of tracked features).
.. [2] J. L. Pech-Pacheco, G. Cristobal, J. Chamorro-Martinez, J. Fernandez-Valdivia,
   "Diatom autofocusing in brightfield microscopy: a comparative study", ICPR 2000
   (the variance of the Laplacian as a focus measure).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from motion4d._validate import check_int, check_positive
from motion4d.types import Tracks

__all__ = ["FrameSelection", "select_frames", "sharpness"]


@dataclass(frozen=True)
class FrameSelection:
    """Keyframes chosen by `select_frames`.

    Attributes
    ----------
    indices : ndarray of shape (K,), int64
        Selected frame indices, increasing.
    sharpness : ndarray of shape (T,)
        Variance of the Laplacian of every frame.
    parallax : ndarray of shape (K - 1,)
        Median feature displacement (pixels) between consecutive keyframes.
    tracks : Tracks
        The KLT tracks over the whole video (reusable as correspondences).
    """

    indices: np.ndarray
    sharpness: np.ndarray
    parallax: np.ndarray
    tracks: Tracks


def _gray(frame: np.ndarray) -> np.ndarray:
    f = np.asarray(frame)
    f = f.astype(np.float32) / 255.0 if f.dtype == np.uint8 else f.astype(np.float32)
    return f.mean(axis=2) if f.ndim == 3 else f


def sharpness(frame: np.ndarray) -> float:
    """Variance of the Laplacian of a frame (higher is sharper) [2]_."""
    return float(ndimage.laplace(_gray(frame)).var())


def _displacement(points: np.ndarray, a: int, b: int) -> tuple[float, int]:
    both = np.isfinite(points[a, :, 0]) & np.isfinite(points[b, :, 0])
    n = int(both.sum())
    if n == 0:
        return 0.0, 0
    d = np.linalg.norm(points[b, both] - points[a, both], axis=1)
    return float(np.median(d)), n


def select_frames(
    frames: np.ndarray,
    *,
    min_parallax: float | None = None,
    min_overlap: float = 0.5,
    window: int = 3,
    max_frames: int | None = None,
    tracks: Tracks | None = None,
) -> FrameSelection:
    """Choose SfM keyframes from a video.

    Parameters
    ----------
    frames : ndarray of shape (T, H, W[, 3])
        The video (uint8 or float in [0, 1]); at least 3 frames.
    min_parallax : float, optional
        Median feature displacement (pixels) that makes a new keyframe; by default
        2 % of the image diagonal.
    min_overlap : float, default 0.5
        Fraction of the last keyframe's tracked features that must still be
        tracked; a keyframe is taken before it drops below.
    window : int, default 3
        Candidates (consecutive frames) among which the sharpest is kept.
    max_frames : int, optional
        Keep at most this many keyframes (evenly spread over the selection).
    tracks : Tracks, optional
        Precomputed tracks of the video (else `motion4d.track.track_klt`).

    Returns
    -------
    FrameSelection

    Raises
    ------
    ValueError
        If the video has fewer than 3 frames, or the camera moves too little for two
        keyframes (the video is too short to select frames from).
    """
    video = np.asarray(frames)
    if video.ndim not in (3, 4) or video.shape[0] < 3:
        n = video.shape[0] if video.ndim in (3, 4) else 0
        raise ValueError(f"video too short to select frames from: {n} frames (need at least 3)")
    t_count, h, w = video.shape[:3]
    diag = float(np.hypot(h, w))
    thr = 0.02 * diag if min_parallax is None else check_positive(min_parallax, "min_parallax")
    if not 0.0 < min_overlap < 1.0:
        raise ValueError(f"min_overlap must be in (0, 1); got {min_overlap}")
    check_int(window, "window", minimum=1)
    if max_frames is not None:
        check_int(max_frames, "max_frames", minimum=2)
    if tracks is None:
        from motion4d.track import track_klt

        tracks = track_klt([_gray(f) for f in video])
    pts = np.asarray(tracks.points, dtype=np.float64)
    if pts.shape[0] != t_count:
        raise ValueError(f"tracks have {pts.shape[0]} frames; the video has {t_count}")
    sharp = np.array([sharpness(f) for f in video])
    keys = [0]
    t = 1
    while t < t_count:
        last = keys[-1]
        visible = max(int(np.isfinite(pts[last, :, 0]).sum()), 1)
        disp, common = _displacement(pts, last, t)
        if disp < thr and common >= min_overlap * visible:
            t += 1
            continue
        # candidates: t and the next frames while the overlap with `last` holds
        cands = [t]
        for u in range(t + 1, min(t + window, t_count)):
            _, c = _displacement(pts, last, u)
            if c < min_overlap * visible:
                break
            cands.append(u)
        best = max(cands, key=lambda u: sharp[u])
        if disp < thr and best != t:
            best = t  # overlap is running out: do not wait
        keys.append(best)
        t = best + 1
    if len(keys) < 2:
        raise ValueError(
            f"video too short to select frames from: the features move less than "
            f"{thr:.1f} px over its {t_count} frames"
        )
    idx = np.array(keys, dtype=np.int64)
    if max_frames is not None and idx.size > max_frames:
        idx = idx[np.unique(np.round(np.linspace(0, idx.size - 1, max_frames)).astype(int))]
    par = np.array([_displacement(pts, a, b)[0] for a, b in itertools.pairwise(idx)])
    return FrameSelection(idx, sharp, par, tracks)
