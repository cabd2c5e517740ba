"""Camera pose accuracy: relative pose AUC (as COLMAP's benchmark) and ATE after Sim(3).

References
----------
.. [1] J. L. Schoenberger, J.-M. Frahm, "Structure-from-Motion Revisited", CVPR 2016;
   the relative pose AUC of COLMAP's reconstruction benchmark
   (``benchmark/reconstruction``): every ordered pair of ground-truth images, the
   error ``max(dR, dt)`` of the relative pose ``cam_j * cam_i^-1`` (geodesic
   rotation angle, angle between translation directions), 180 degrees for a pair
   with an unregistered image, the area under the recall-error curve up to each
   threshold divided by the threshold.
.. [2] S. Umeyama, "Least-squares estimation of transformation parameters between
   two point patterns", IEEE TPAMI 13(4), 1991.
.. [3] J. Sturm, N. Engelhard, F. Endres, W. Burgard, D. Cremers, "A Benchmark for
   the Evaluation of RGB-D SLAM Systems", IROS 2012 (the absolute trajectory error).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from motion4d.types import Camera

__all__ = [
    "PoseErrors",
    "align_similarity",
    "evaluate_poses",
    "pose_auc",
    "relative_pose_errors",
]

#: Thresholds (degrees) of the AUC reported by `evaluate_poses`.
AUC_THRESHOLDS = (1.0, 3.0, 5.0, 10.0)


@dataclass(frozen=True)
class PoseErrors:
    """Accuracy of a set of estimated cameras against the ground truth.

    Attributes
    ----------
    auc : dict of float to float
        AUC (percent, 0..100) of the relative pose error at each threshold (degrees).
    ate : float
        RMS camera-centre error after the Sim(3) alignment, in ground-truth units
        (NaN with fewer than 3 registered images).
    num_images, num_registered : int
        Ground-truth images and how many of them the prediction has.
    median_rotation_error, median_translation_error : float
        Medians (degrees) over the pairs of registered images.
    scale : float
        Scale of the alignment (prediction to ground truth).
    """

    auc: dict[float, float]
    ate: float
    num_images: int
    num_registered: int
    median_rotation_error: float
    median_translation_error: float
    scale: float = float("nan")

    def as_dict(self) -> dict[str, float | int]:
        """Flat JSON-friendly view (``auc@1`` ... ``ate``)."""
        out: dict[str, float | int] = {f"auc@{t:g}": v for t, v in self.auc.items()}
        out.update(
            ate=self.ate,
            num_images=self.num_images,
            num_registered=self.num_registered,
            median_rotation_error=self.median_rotation_error,
            median_translation_error=self.median_translation_error,
            scale=self.scale,
        )
        return out


def _angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (degrees) between vectors, by atan2 of the cross and dot products (exact near 0)."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.einsum("...i,...i->...", a, b)
    return np.degrees(np.arctan2(cross, dot))


def _rotation_angle(r: np.ndarray) -> np.ndarray:
    """Geodesic angle (degrees) of rotation matrices, by atan2 (exact near 0)."""
    axis = np.stack(
        [r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]],
        axis=-1,
    )
    sin = 0.5 * np.linalg.norm(axis, axis=-1)
    cos = 0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0)
    return np.degrees(np.arctan2(sin, cos))


def relative_pose_errors(
    pred: Mapping[str, Camera], gt: Mapping[str, Camera]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Relative pose errors over every ordered pair of ground-truth images [1]_.

    Parameters
    ----------
    pred, gt : mapping of str to Camera
        World-to-camera cameras keyed by image name; `pred` may miss images.

    Returns
    -------
    errors : ndarray of shape (P,)
        ``max(dR, dt)`` in degrees per ordered pair, 180 where an image of the pair
        is not in `pred`.
    rotation, translation : ndarray of shape (Q,)
        dR and dt of the Q pairs whose images are both registered.
    """
    names = sorted(gt)
    reg = np.array([n in pred for n in names])
    i, j = np.nonzero(~np.eye(len(names), dtype=bool))
    errors = np.full(i.size, 180.0)
    both = reg[i] & reg[j]
    if not both.any():
        return errors, np.zeros(0), np.zeros(0)

    def stack(cams: Mapping[str, Camera]) -> tuple[np.ndarray, np.ndarray]:
        rs = np.stack([cams[n].R if n in cams else np.eye(3) for n in names])
        ts = np.stack([cams[n].t if n in cams else np.zeros(3) for n in names])
        return rs, ts

    def relative(rs: np.ndarray, ts: np.ndarray, a: np.ndarray, b: np.ndarray):
        r = rs[b] @ np.transpose(rs[a], (0, 2, 1))
        t = ts[b] - np.einsum("nij,nj->ni", r, ts[a])
        return r, t

    a, b = i[both], j[both]
    r_gt, t_gt = relative(*stack(gt), a, b)
    r_est, t_est = relative(*stack(pred), a, b)
    d_rot = _rotation_angle(np.transpose(r_est, (0, 2, 1)) @ r_gt)
    d_trans = _angle_between(t_est, t_gt)
    errors[both] = np.maximum(d_rot, d_trans)
    return errors, d_rot, d_trans


def pose_auc(errors: np.ndarray, thresholds: Sequence[float] = AUC_THRESHOLDS) -> dict:
    """Area under the recall-error curve up to each threshold, as a percentage [1]_.

    Parameters
    ----------
    errors : ndarray of shape (P,)
        Non-negative errors (degrees); at least one.
    thresholds : sequence of float
        Positive thresholds.

    Returns
    -------
    dict of float to float
        Threshold -> AUC in [0, 100].
    """
    e = np.sort(np.asarray(errors, dtype=np.float64).ravel())
    if e.size == 0:
        raise ValueError("errors must hold at least one value")
    recall = np.arange(1, e.size + 1) / e.size
    e = np.r_[0.0, e]
    recall = np.r_[0.0, recall]
    out = {}
    for thr in thresholds:
        if not thr > 0:
            raise ValueError(f"thresholds must be > 0; got {thr}")
        last = int(np.searchsorted(e, thr))
        x = np.r_[e[:last], thr]
        y = np.r_[recall[:last], recall[last - 1]]
        out[float(thr)] = float(100.0 * np.trapezoid(y, x) / thr)
    return out


def align_similarity(
    source: np.ndarray, target: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares similarity ``target ~ s R source + t`` (Umeyama [2]_).

    Parameters
    ----------
    source, target : ndarray of shape (N, 3)
        Corresponding points, N >= 3 and not all collinear for a unique rotation.

    Returns
    -------
    scale : float
    rotation : ndarray of shape (3, 3)
    translation : ndarray of shape (3,)
    """
    from motion4d.geometry.pointmaps import fit_similarity

    return fit_similarity(source, target)


def evaluate_poses(
    pred: Mapping[str, Camera],
    gt: Mapping[str, Camera],
    *,
    thresholds: Sequence[float] = AUC_THRESHOLDS,
) -> PoseErrors:
    """Compare estimated cameras with the ground truth ([1]_, [3]_).

    Parameters
    ----------
    pred : mapping of str to Camera
        Estimated world-to-camera cameras by image name (any gauge: the relative
        errors are gauge-free, the ATE is measured after a Sim(3) alignment of the
        camera centres).
    gt : mapping of str to Camera
        Ground truth, at least 2 images.
    thresholds : sequence of float, default (1, 3, 5, 10)
        AUC thresholds in degrees.

    Returns
    -------
    PoseErrors

    Raises
    ------
    ValueError
        If `gt` has fewer than 2 images.
    """
    if len(gt) < 2:
        raise ValueError(f"the ground truth must have at least 2 images; got {len(gt)}")
    names = sorted(n for n in gt if n in pred)
    errors, d_rot, d_trans = relative_pose_errors(pred, gt)
    auc = pose_auc(errors, thresholds)
    ate, scale = float("nan"), float("nan")
    if len(names) >= 3:
        from motion4d.geometry.camera import camera_center

        src = np.stack([camera_center(pred[n]) for n in names])
        dst = np.stack([camera_center(gt[n]) for n in names])
        scale, rot, trans = align_similarity(src, dst)
        moved = scale * src @ rot.T + trans
        ate = float(np.sqrt(np.mean(np.sum((moved - dst) ** 2, axis=1))))
    return PoseErrors(
        auc=auc,
        ate=ate,
        num_images=len(gt),
        num_registered=len(names),
        median_rotation_error=float(np.median(d_rot)) if d_rot.size else float("nan"),
        median_translation_error=float(np.median(d_trans)) if d_trans.size else float("nan"),
        scale=float(scale),
    )
