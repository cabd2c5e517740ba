"""Segmentation quality: misclassification error under the best label matching.

The Hopkins 155 convention [1]_: the error of a sequence is the fraction of
points whose predicted group differs from the ground truth once predicted
clusters are matched one-to-one to true groups so as to agree on as many
points as possible. The matching is a linear assignment problem solved by the
Hungarian method (`scipy.optimize.linear_sum_assignment`).

References
----------
.. [1] R. Tron and R. Vidal, "A Benchmark for the Comparison of 3-D Motion
   Segmentation Algorithms", CVPR 2007.
"""

from __future__ import annotations

import numpy as np

__all__ = ["best_match_labels", "confusion_matrix", "misclassification_error"]


def check_label_pair(
    labels_true: object,
    labels_pred: object,
    *,
    ndims: tuple[int, ...] = (1,),
    shape: str = "(N,)",
) -> tuple[np.ndarray, np.ndarray]:
    """Validate true and predicted integer labels of one shape -> both as int64.

    Parameters
    ----------
    labels_true, labels_pred : array_like of int or bool
    ndims : tuple of int, default (1,)
        The accepted numbers of dimensions.
    shape : str, default "(N,)"
        The accepted shapes, as the error message names them.

    Returns
    -------
    labels_true, labels_pred : ndarray of int64

    Raises
    ------
    ValueError
        If an array has another number of dimensions, or the two shapes differ.
    TypeError
        If an array does not hold integers.
    """
    t = np.asarray(labels_true)
    p = np.asarray(labels_pred)
    for name, arr in (("labels_true", t), ("labels_pred", p)):
        if arr.ndim not in ndims:
            raise ValueError(f"{name} must have shape {shape}; got {arr.shape}")
        if not (np.issubdtype(arr.dtype, np.integer) or arr.dtype == np.bool_):
            raise TypeError(f"{name} must hold integer labels; got dtype {arr.dtype}")
    if t.shape != p.shape:
        raise ValueError(f"labels_pred must have the shape of labels_true {t.shape}; got {p.shape}")
    return t.astype(np.int64), p.astype(np.int64)


def confusion_matrix(
    labels_true: object, labels_pred: object
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Count the points of each (true group, predicted cluster) pair.

    Points whose true label is -1 (outliers) are left out.

    Parameters
    ----------
    labels_true, labels_pred : array_like of shape (N,), int

    Returns
    -------
    counts : ndarray of shape (G, C), int64
        ``counts[g, c]`` points of true group ``groups[g]`` predicted in ``clusters[c]``.
    groups : ndarray of shape (G,), int64
    clusters : ndarray of shape (C,), int64
    """
    t, p = check_label_pair(labels_true, labels_pred)
    keep = t >= 0
    t, p = t[keep], p[keep]
    groups, ti = np.unique(t, return_inverse=True)
    clusters, pi = np.unique(p, return_inverse=True)
    counts = np.zeros((groups.size, clusters.size), dtype=np.int64)
    np.add.at(counts, (ti, pi), 1)
    return counts, groups, clusters


def best_match_labels(labels_true: object, labels_pred: object) -> np.ndarray:
    """Relabel `labels_pred` with the true labels of their best one-to-one match.

    Parameters
    ----------
    labels_true, labels_pred : array_like of shape (N,), int

    Returns
    -------
    ndarray of shape (N,), int64
        Predicted clusters renamed to their matched true group; clusters left
        unmatched (more clusters than groups) get new labels above the largest
        true label.
    """
    from scipy.optimize import linear_sum_assignment

    _, p = check_label_pair(labels_true, labels_pred)
    counts, groups, clusters = confusion_matrix(labels_true, labels_pred)
    rows, cols = linear_sum_assignment(counts, maximize=True)
    mapping = {int(clusters[c]): int(groups[r]) for r, c in zip(rows, cols, strict=True)}
    nxt = int(groups.max()) + 1 if groups.size else 0
    for c in np.unique(p):
        if int(c) not in mapping:
            mapping[int(c)] = nxt
            nxt += 1
    return np.array([mapping[int(v)] for v in p], dtype=np.int64)


def misclassification_error(labels_true: object, labels_pred: object) -> float:
    """Fraction of points misclassified under the best cluster-to-group matching.

    Parameters
    ----------
    labels_true : array_like of shape (N,), int
        Ground-truth groups; -1 marks outliers, which are not counted.
    labels_pred : array_like of shape (N,), int
        Predicted clusters (any integer names; their number may differ from
        the number of true groups: unmatched points count as errors).

    Returns
    -------
    float
        Error in [0, 1]; 0.0 when there is no inlier point.

    Raises
    ------
    ValueError
        If the arrays are not 1-D of the same length.
    TypeError
        If they do not hold integers.

    Examples
    --------
    >>> misclassification_error([0, 0, 1, 1], [1, 1, 0, 0])
    0.0
    >>> misclassification_error([0, 0, 1, 1], [0, 0, 0, 1])
    0.25
    """
    from scipy.optimize import linear_sum_assignment

    counts, _, _ = confusion_matrix(labels_true, labels_pred)
    total = int(counts.sum())
    if total == 0:
        return 0.0
    rows, cols = linear_sum_assignment(counts, maximize=True)
    return float(1.0 - counts[rows, cols].sum() / total)
