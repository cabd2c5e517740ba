"""The factorization engine: cameras and shape from tracks visible in every keyframe.

The tracks (`motion4d.track.track_klt` over the video) that are visible in every
keyframe, and off the moving-object masks when given, form the complete
measurement matrix W (2F x N); `motion4d.geometry.factorization.tomasi_kanade`
factors it into orthographic cameras and a metric shape [1]_ (``affine=True``
keeps the affine factors, no metric upgrade).

References
----------
.. [1] C. Tomasi, T. Kanade, "Shape and motion from image streams under
   orthography: a factorization method", IJCV 9(2), 1992.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from motion4d.geometry.factorization import tomasi_kanade
from motion4d.sfm._common import SfMResult
from motion4d.types import Tracks

__all__ = ["reconstruct_factorization"]


def reconstruct_factorization(
    tracks: Tracks,
    frame_indices: Sequence[int],
    image_names: Sequence[str],
    *,
    affine: bool = False,
    masks: np.ndarray | None = None,
    min_points: int = 8,
) -> SfMResult:
    """Factor the complete tracks of the keyframes into cameras and points [1]_.

    Parameters
    ----------
    tracks : Tracks
        Tracks over the whole video.
    frame_indices : sequence of int
        Keyframes (rows of `tracks`).
    image_names : sequence of str
        Their image names.
    affine : bool, default False
        Affine cameras (no orthographic metric upgrade).
    masks : ndarray of shape (K, H, W), bool, optional
        Moving-object masks of the keyframes: tracks that fall on them are dropped.
    min_points : int, default 8
        Fewest complete tracks accepted.

    Returns
    -------
    SfMResult
        ``cameras`` is empty (orthographic / affine cameras are not pinhole
        cameras); ``model`` is the `motion4d.geometry.factorization.Factorization`
        (motion matrix, translation, shape), ``points`` the shape (N, 3) and
        ``stats`` holds ``num_tracks`` and ``num_frames``. Falsy when too few tracks
        are complete or the metric upgrade fails.
    """
    idx = np.asarray(frame_indices, dtype=np.int64)
    pts = np.asarray(tracks.points, dtype=np.float64)[idx]
    keep = np.isfinite(pts).all(axis=(0, 2))
    if masks is not None:
        h, w = masks.shape[1:]
        for k in range(len(idx)):
            xy = np.round(np.nan_to_num(pts[k], nan=-1.0)).astype(int)
            inside = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
            hit = np.zeros(len(xy), dtype=bool)
            hit[inside] = masks[k][xy[inside, 1], xy[inside, 0]]
            keep &= ~hit
    names = tuple(image_names)
    empty = (np.zeros((0, 3)), np.zeros((0, 3), np.uint8))
    if keep.sum() < min_points:
        return SfMResult(
            {},
            *empty,
            names,
            float("nan"),
            "factorization",
            message=f"only {int(keep.sum())} tracks are visible in every keyframe "
            f"(need {min_points})",
        )
    w_mat = pts[:, keep].transpose(0, 2, 1).reshape(2 * len(idx), -1)
    fac = tomasi_kanade(w_mat, metric_upgrade=not affine)
    rmse = float(np.sqrt(2.0) * fac.residual)
    msg = "" if (affine or fac) else f"metric upgrade failed: {fac.message}"
    shape = np.asarray(fac.shape[:3].T, dtype=np.float64)
    return SfMResult(
        {},
        shape,
        np.full((shape.shape[0], 3), 128, np.uint8),
        names,
        rmse,
        "factorization",
        message=msg,
        model=fac,
        stats={"num_tracks": float(keep.sum()), "num_frames": float(len(idx))},
    )
