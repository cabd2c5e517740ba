"""Keyframe selection from a video for SfM: parallax from motion4d tracks, sharpness, no duplicates.

A video has far more frames than SfM needs, many of them near-duplicates (the
camera barely moved) or motion-blurred. `select_frames` tracks KLT features
through the whole video (`motion4d.track.track_klt`) and measures the image
motion of every frame as the median displacement of the features tracked from
the previous frame; summed along the video it gives each frame's position on
the path of image motion, ``path[t]`` (pixels). It then walks the path
greedily, as keyframe-based visual odometry does [1]_: the next keyframe is
the sharpest frame [2]_ among the candidates whose motion since the last
keyframe lies between `min_parallax` and `max_parallax` pixels. So
consecutive keyframes are never near-duplicates (less than `min_parallax`
apart), always overlap (at most `max_parallax` apart) and, when the camera
shakes, the sharp frames between blurred ones are the ones kept: the more
slowly the camera moves, the more frames compete.

Why the motion is chained from frame to frame instead of read from the tracks
shared with the last keyframe: on a blurred, shaking video the tracker loses
about a fifth of its features every frame (`motion4d.sfm` measured this on a
handheld walk), so "half of the last keyframe's features are lost" — the
classic overlap test [1]_ — fires every two or three frames whatever the view
overlap, and forced a keyframe at that very frame, whatever its blur. The
chained displacement does not depend on how long features survive; it
over-estimates the view change when the camera shakes back and forth, which
errs on the side of more overlap.

`max_frames` keeps the keyframes evenly spread along the path: the parallax
bounds grow until no more than `max_frames` keyframes are needed, so a small
budget keeps the whole video with larger (but bounded) steps, still choosing
sharp frames, instead of dropping every other keyframe regardless of motion
and blur.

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

__all__ = ["FrameSelection", "motion_path", "select_frames", "sharpness"]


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
        Image motion (pixels along `motion_path`) between consecutive keyframes.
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


def motion_path(tracks: Tracks, *, lost: float) -> np.ndarray:
    """Cumulative image motion of a video: the sum of median frame-to-frame displacements.

    Parameters
    ----------
    tracks : Tracks
        Feature tracks of the video (F frames).
    lost : float
        Motion counted for a step where no feature is tracked from one frame to the
        next (a cut, or the tracker lost everything); `select_frames` counts the
        image diagonal: the view changed completely.

    Returns
    -------
    ndarray of shape (F,), float64
        ``path[0] = 0`` and ``path[t] - path[t-1]`` = the median displacement (pixels)
        of the features visible in both frames.
    """
    pts = np.asarray(tracks.points, dtype=np.float64)
    d = np.linalg.norm(pts[1:] - pts[:-1], axis=2)  # NaN unless tracked in both
    ok = np.isfinite(d)
    step = np.full(d.shape[0], float(lost))
    has = ok.any(axis=1)
    step[has] = np.nanmedian(d[has], axis=1)
    return np.concatenate([[0.0], np.cumsum(step)])


def _walk(path: np.ndarray, sharp: np.ndarray, lo: float, hi: float) -> list[int]:
    """Greedy keyframes: the sharpest frame at a motion in [lo, hi) from the last one."""
    keys = [0]
    n = path.size
    while True:
        last = keys[-1]
        moved = path[last + 1 :] - path[last]
        first = int(np.searchsorted(moved, lo, side="left"))
        if first >= moved.size:
            return keys
        stop = max(int(np.searchsorted(moved, hi, side="left")), first + 1)
        cands = np.arange(first, min(stop, moved.size)) + last + 1
        keys.append(int(cands[np.argmax(sharp[cands])]))
        if keys[-1] >= n - 1:
            return keys


def select_frames(
    frames: np.ndarray,
    *,
    min_parallax: float | None = None,
    max_parallax: float | None = None,
    max_frames: int | None = None,
    tracks: Tracks | None = None,
) -> FrameSelection:
    """Choose SfM keyframes from a video.

    Parameters
    ----------
    frames : ndarray of shape (T, H, W[, 3])
        The video (uint8 or float in [0, 1]); at least 3 frames.
    min_parallax : float, optional
        Least image motion (pixels, median feature displacement chained from frame to
        frame) between consecutive keyframes; by default 2 % of the image diagonal.
    max_parallax : float, optional
        Most image motion between consecutive keyframes; the sharpest frame between
        the two bounds is kept. By default twice `min_parallax` (one keyframe per
        `min_parallax` of motion on average, each chosen among about that much motion).
    max_frames : int, optional
        Keep at most this many keyframes: both bounds are scaled up until the walk
        needs no more (the keyframes stay spread over the whole video).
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
    lo = 0.02 * diag if min_parallax is None else check_positive(min_parallax, "min_parallax")
    hi = 2.0 * lo if max_parallax is None else check_positive(max_parallax, "max_parallax")
    if hi < lo:
        raise ValueError(f"max_parallax must be >= min_parallax ({lo:g}); got {hi:g}")
    if max_frames is not None:
        check_int(max_frames, "max_frames", minimum=2)
    if tracks is None:
        from motion4d.track import track_klt

        tracks = track_klt([_gray(f) for f in video])
    if tracks.points.shape[0] != t_count:
        raise ValueError(f"tracks have {tracks.points.shape[0]} frames; the video has {t_count}")
    path = motion_path(tracks, lost=diag)
    sharp = np.array([sharpness(f) for f in video])
    keys = _walk(path, sharp, lo, hi)
    if len(keys) < 2:
        raise ValueError(
            f"video too short to select frames from: the features move less than "
            f"{lo:.1f} px over its {t_count} frames"
        )
    while max_frames is not None and len(keys) > max_frames:
        scale = len(keys) / max_frames * 1.02
        lo, hi = lo * scale, hi * scale
        keys = _walk(path, sharp, lo, hi)
    idx = np.array(keys, dtype=np.int64)
    par = np.array([path[b] - path[a] for a, b in itertools.pairwise(idx)])
    return FrameSelection(idx, sharp, par, tracks)
