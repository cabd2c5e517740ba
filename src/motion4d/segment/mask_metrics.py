"""Quality of dense segmentations: matched IoU, boundary F-measure, labelled fraction.

Predicted layers carry arbitrary indices, so each true layer is matched to at
most one predicted layer by the Hungarian method (`linear_sum_assignment`) on
the IoU matrix, the matching that maximises the total IoU; a true layer left
without a partner scores 0. The boundary F-measure follows the DAVIS
benchmark [1]_: boundary pixels of the two masks are matched within a
tolerance of ``bound_th`` times the image diagonal, and F is the harmonic mean
of the boundary precision and recall.

References
----------
.. [1] F. Perazzi, J. Pont-Tuset, B. McWilliams, L. Van Gool, M. Gross,
   A. Sorkine-Hornung, "A Benchmark Dataset and Evaluation Methodology for Video
   Object Segmentation", CVPR 2016 (region similarity J and contour accuracy F).
.. [2] D. Martin, C. Fowlkes, J. Malik, "Learning to detect natural image
   boundaries using local brightness, color, and texture cues", TPAMI 26(5), 2004
   (the boundary precision / recall).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion4d.segment.metrics import check_label_pair

__all__ = [
    "UNLABELLED",
    "MaskScores",
    "boundary_f_measure",
    "evaluate_masks",
    "foreground_mask",
    "iou",
    "iou_matrix",
    "labelled_fraction",
    "match_layers",
]

UNLABELLED = -1
"""Label of a pixel assigned to no layer (written as 255 in PNG label maps)."""


_MAPS = {"ndims": (2, 3), "shape": "(H, W) or (T, H, W)"}


def iou(mask_true: object, mask_pred: object) -> float:
    """Intersection over union of two boolean masks (1 when both are empty).

    Parameters
    ----------
    mask_true, mask_pred : array_like of bool, same shape

    Returns
    -------
    float
    """
    a = np.asarray(mask_true, bool)
    b = np.asarray(mask_pred, bool)
    if a.shape != b.shape:
        raise ValueError(f"mask_pred must have the shape of mask_true {a.shape}; got {b.shape}")
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else float(np.count_nonzero(a & b)) / union


def iou_matrix(
    labels_true: object, labels_pred: object
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IoU of every (true layer, predicted layer) pair.

    Unlabelled predictions (negative labels) belong to no predicted layer, so
    they count against the recall of every true layer; true pixels with a
    negative label are ignored.

    Parameters
    ----------
    labels_true, labels_pred : array_like of shape (H, W) or (T, H, W), int

    Returns
    -------
    ious : ndarray of shape (G, C), float64
    groups : ndarray of shape (G,), int64
        True layer ids.
    clusters : ndarray of shape (C,), int64
        Predicted layer ids.
    """
    t, p = check_label_pair(labels_true, labels_pred, **_MAPS)
    keep = t >= 0
    t, p = t[keep], p[keep]
    groups = np.unique(t)
    clusters = np.unique(p[p >= 0])
    if len(groups) == 0 or len(clusters) == 0:
        return np.zeros((len(groups), len(clusters))), groups, clusters
    gi = np.searchsorted(groups, t)
    labelled = p >= 0
    ci = np.searchsorted(clusters, p[labelled])
    inter = np.zeros((len(groups), len(clusters)), np.int64)
    np.add.at(inter, (gi[labelled], ci), 1)
    size_t = np.bincount(gi, minlength=len(groups))
    size_p = np.bincount(ci, minlength=len(clusters))
    union = size_t[:, None] + size_p[None, :] - inter
    return inter / np.maximum(union, 1), groups, clusters


def match_layers(labels_true: object, labels_pred: object) -> dict[int, int]:
    """Hungarian matching of predicted layers to true layers, maximising the total IoU.

    Returns
    -------
    dict
        ``{predicted id: true id}`` for the matched pairs (unmatched layers are absent).
    """
    from scipy.optimize import linear_sum_assignment

    ious, groups, clusters = iou_matrix(labels_true, labels_pred)
    if ious.size == 0:
        return {}
    rows, cols = linear_sum_assignment(-ious)
    return {int(clusters[c]): int(groups[r]) for r, c in zip(rows, cols, strict=True)}


def _boundary(mask: np.ndarray) -> np.ndarray:
    """One-pixel-wide inner boundary of a boolean mask (image border excluded)."""
    from scipy import ndimage

    if not mask.any():
        return np.zeros_like(mask)
    eroded = ndimage.binary_erosion(mask, structure=np.ones((3, 3), bool), border_value=1)
    return mask & ~eroded


def boundary_f_measure(mask_true: object, mask_pred: object, *, bound_th: float = 0.008) -> float:
    """Boundary F-measure of a predicted mask (the DAVIS contour accuracy F [1]_).

    Parameters
    ----------
    mask_true, mask_pred : array_like of shape (H, W), bool
    bound_th : float, default 0.008
        Matching tolerance as a fraction of the image diagonal (>= 1 is taken
        as pixels), the DAVIS default.

    Returns
    -------
    float
        ``2 P R / (P + R)`` where P (R) is the fraction of predicted (true)
        boundary pixels within the tolerance of a true (predicted) boundary
        pixel [2]_; 1 when both masks are empty, 0 when only one is.
    """
    from scipy import ndimage

    a = np.asarray(mask_true, bool)
    b = np.asarray(mask_pred, bool)
    if a.ndim != 2 or a.shape != b.shape:
        raise ValueError(
            f"mask_true and mask_pred must be (H, W) of the same shape; got {a.shape}, {b.shape}"
        )
    if not bound_th > 0:
        raise ValueError(f"bound_th must be > 0; got {bound_th}")
    radius = bound_th if bound_th >= 1 else bound_th * np.hypot(*a.shape)
    radius = max(1, int(np.ceil(radius)))
    bt, bp = _boundary(a), _boundary(b)
    nt, np_ = int(bt.sum()), int(bp.sum())
    if nt == 0 and np_ == 0:
        return 1.0
    if nt == 0 or np_ == 0:
        return 0.0
    disk = np.hypot(*np.mgrid[-radius : radius + 1, -radius : radius + 1]) <= radius
    near_t = ndimage.binary_dilation(bt, structure=disk)
    near_p = ndimage.binary_dilation(bp, structure=disk)
    precision = np.count_nonzero(bp & near_t) / np_
    recall = np.count_nonzero(bt & near_p) / nt
    if precision + recall == 0:
        return 0.0
    return float(2 * precision * recall / (precision + recall))


def labelled_fraction(labels: object) -> float:
    """Fraction of pixels assigned to a layer (label >= 0)."""
    arr = np.asarray(labels)
    if arr.size == 0:
        raise ValueError("labels must not be empty")
    return float(np.count_nonzero(arr >= 0)) / arr.size


def foreground_mask(labels: object, *, background: int = 0) -> np.ndarray:
    """Boolean moving-object mask: every labelled pixel not on the background layer."""
    arr = np.asarray(labels)
    return (arr >= 0) & (arr != background)


@dataclass(frozen=True)
class MaskScores:
    """Scores of a dense segmentation against ground truth.

    Attributes
    ----------
    mean_iou : float
        Mean over the true layers of the IoU with their matched predicted layer.
    layer_iou : dict
        ``{true layer id: IoU}``.
    boundary_f : float
        Mean over frames and matched true layers of the boundary F-measure.
    labelled_fraction : float
        Fraction of predicted pixels assigned to a layer.
    """

    mean_iou: float
    layer_iou: dict
    boundary_f: float
    labelled_fraction: float


def evaluate_masks(
    labels_true: object, labels_pred: object, *, bound_th: float = 0.008
) -> MaskScores:
    """Matched per-layer IoU, boundary F and labelled fraction of a segmentation.

    The matching (`match_layers`) is computed once over all frames, so a layer
    must keep its identity through the video to score well.

    Parameters
    ----------
    labels_true, labels_pred : array_like of shape (H, W) or (T, H, W), int
        True and predicted layer ids; negative = unlabelled.
    bound_th : float, default 0.008
        Boundary tolerance (see `boundary_f_measure`).

    Returns
    -------
    MaskScores
    """
    from scipy.optimize import linear_sum_assignment

    t, p = check_label_pair(labels_true, labels_pred, **_MAPS)
    ious, groups, clusters = iou_matrix(t, p)
    if len(groups) == 0:
        raise ValueError("labels_true holds no labelled pixel")
    layer_iou = {int(g): 0.0 for g in groups}
    pairs: list[tuple[int, int]] = []
    if ious.size:
        rows, cols = linear_sum_assignment(-ious)
        for r, c in zip(rows, cols, strict=True):
            layer_iou[int(groups[r])] = float(ious[r, c])
            pairs.append((int(groups[r]), int(clusters[c])))
    matched = {g for g, _ in pairs}
    t3 = t if t.ndim == 3 else t[None]
    p3 = p if p.ndim == 3 else p[None]
    fs = []
    for ft, fp in zip(t3, p3, strict=True):
        for g, c in pairs:
            fs.append(boundary_f_measure(ft == g, fp == c, bound_th=bound_th))
        fs.extend(0.0 for g in groups if g not in matched and (ft == g).any())
    return MaskScores(
        mean_iou=float(np.mean(list(layer_iou.values()))),
        layer_iou=layer_iou,
        boundary_f=float(np.mean(fs)) if fs else 0.0,
        labelled_fraction=labelled_fraction(p),
    )
