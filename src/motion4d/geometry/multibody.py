"""Multi-body and articulated affine structure from motion.

Given labels (for example from `motion4d.segment.segment_tracks`, passed in: geometry
does not import segment), each body gets its own shape and motion from `affine_sfm`.
Two bodies linked by a joint share a point whose trajectory both affine motions
produce, A_a s_a + t_a = A_b s_b + t_b for every frame; a hinge shares a line of such
points (Yan and Pollefeys [1]_; `motion4d.segment.detect_articulation` tells the kind
from the principal angles of the two motion subspaces).

References
----------
.. [1] J. Yan and M. Pollefeys, "A Factorization-Based Approach for Articulated
   Nonrigid Shape, Motion and Kinematic Chain Recovery From Video", TPAMI 30(5), 2008.
.. [2] J. Costeira and T. Kanade, "A Multibody Factorization Method for Independently
   Moving Objects", IJCV 29(3), 1998.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion4d.geometry.factorization import Factorization, affine_sfm

__all__ = ["Joint", "multibody_sfm", "recover_joint"]


def multibody_sfm(
    w: np.ndarray, labels: np.ndarray, *, camera: str = "orthographic"
) -> dict[int, Factorization]:
    """A shape and a motion per labelled body [2]_ (`affine_sfm` on each body's columns).

    Parameters
    ----------
    w : ndarray of shape (2F, N)
        Tracks of all bodies (NaN where not seen).
    labels : ndarray of shape (N,), int
        Body of each track; negative labels (outliers) are skipped.
    camera : {"orthographic", "affine"}, default "orthographic"
        As in `affine_sfm`.

    Returns
    -------
    dict of int to Factorization
        One entry per label with at least 4 tracks; smaller bodies are left out.

    Raises
    ------
    ValueError
        If `labels` does not have one entry per column of `w`.
    """
    arr = np.asarray(w, dtype=np.float64)
    lab = np.asarray(labels).ravel()
    if arr.ndim != 2 or lab.shape != (arr.shape[1],):
        raise ValueError(f"labels must have shape ({arr.shape[-1]},); got {lab.shape}")
    if not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(f"labels must be integers; got dtype {lab.dtype}")
    out: dict[int, Factorization] = {}
    for body in np.unique(lab[lab >= 0]):
        cols = np.nonzero(lab == body)[0]
        if len(cols) >= 4:
            out[int(body)] = affine_sfm(arr[:, cols], camera=camera)
    return out


@dataclass(frozen=True)
class Joint:
    """The link between two affine bodies.

    Parameters
    ----------
    kind : {"joint", "axis", "none"}
        Universal joint (one shared point), hinge (a shared line), or no consistent link.
    trajectory : ndarray of shape (2F,)
        Image trajectory of the joint (a point of the axis for a hinge).
    point_a, point_b : ndarray of shape (3,)
        The joint in each body's shape coordinates.
    axis_a, axis_b : ndarray of shape (3,) or None
        Hinge direction in each body's coordinates (unit), or None.
    residual : float
        RMS of A_a s_a + t_a - (A_b s_b + t_b) over the frames.
    """

    kind: str
    trajectory: np.ndarray
    point_a: np.ndarray
    point_b: np.ndarray
    axis_a: np.ndarray | None
    axis_b: np.ndarray | None
    residual: float


def recover_joint(a: Factorization, b: Factorization, *, tolerance: float = 1e-6) -> Joint:
    """Joint or hinge axis between two bodies fitted in the same images [1]_.

    Solves [A_a, -A_b] [s_a; s_b] = t_b - t_a in least squares (2F equations, 6
    unknowns). A hinge makes the system rank 5 (A_a d_a = A_b d_b along the axis); its
    null direction gives the axis and the minimum-norm solution a point on it.

    Parameters
    ----------
    a, b : Factorization
        `affine_sfm` results of the two bodies (same frames).
    tolerance : float, default 1e-6
        Relative singular value below which a direction counts as null (the hinge axis).

    Returns
    -------
    Joint

    Raises
    ------
    ValueError
        If the two fits do not have the same frames.
    """
    if a.motion.shape != b.motion.shape or a.motion.shape[1] != 3:
        raise ValueError(
            "both bodies need (2F, 3) motions of the same frames; "
            f"got {a.motion.shape}, {b.motion.shape}"
        )
    m = np.hstack([a.motion, -b.motion])
    rhs = b.translation - a.translation
    u, sv, vt = np.linalg.svd(m, full_matrices=False)
    null = sv < tolerance * sv[0]
    keep = ~null
    sol = vt[keep].T @ ((u[:, keep].T @ rhs) / sv[keep])
    res = float(np.sqrt(np.mean((m @ sol - rhs) ** 2)))
    scale = float(np.sqrt(np.mean(rhs**2))) + float(np.sqrt(np.mean(a.translation**2))) + 1e-300
    axis_a = axis_b = None
    if res > 1e-3 * scale + 1e-9:
        kind = "none"
    elif null.sum() == 1:
        kind = "axis"
        d = vt[null][0]
        axis_a = d[:3] / np.linalg.norm(d[:3])
        axis_b = d[3:] / np.linalg.norm(d[3:])
    elif null.sum() == 0:
        kind = "joint"
    else:
        kind = "none"
    traj = a.motion @ sol[:3] + a.translation
    return Joint(kind, traj, sol[:3], sol[3:], axis_a, axis_b, res)
