"""Articulated motion: joints and axes between two rigid parts (Yan and Pollefeys [1]_).

Two rigid parts linked by a universal joint share the joint's trajectory, so
their (uncentered, rank-4) affine motion subspaces meet in a 1-D subspace and
the union has rank 7; parts linked by a hinge also share the axis direction
and their subspaces meet in 2-D (union rank 6); independent parts give rank 8
and no intersection. The dimension of the intersection is read from the
principal angles between the two motion subspaces.

References
----------
.. [1] J. Yan and M. Pollefeys, "A Factorization-Based Approach for Articulated
   Nonrigid Shape, Motion and Kinematic Chain Recovery From Video", TPAMI
   30(5), 2008; and "A General Framework for Motion Segmentation", ECCV 2006.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from motion4d.segment.subspace import measurement_matrix, require_complete
from motion4d.types import Tracks

__all__ = ["Articulation", "detect_articulation"]

_KINDS = {0: "independent", 1: "joint", 2: "axis"}


@dataclass(frozen=True)
class Articulation:
    """How two rigid parts are linked.

    Falsy when the parts are too small or degenerate to decide (``message``).

    Parameters
    ----------
    kind : {"independent", "joint", "axis", "same"}
        No link; a universal joint (1-D intersection); a hinge axis (2-D
        intersection); or (>= 3-D intersection) the same motion.
    intersection_dim : int
        Number of principal angles below `angle_tolerance`.
    angles : ndarray of shape (min(r1, r2),)
        Principal angles (radians, increasing) between the motion subspaces.
    ranks : tuple of int
        Ranks used for the two subspaces.
    joint_direction : ndarray of shape (2F,) or None
        Unit vector of the shared trajectory direction (the joint's image
        trajectory up to scale) for a joint or axis, else None.
    message : str
        Empty on success.
    """

    kind: str
    intersection_dim: int
    angles: np.ndarray
    ranks: tuple[int, int]
    joint_direction: np.ndarray | None = None
    message: str = ""

    def __bool__(self) -> bool:
        return not self.message


def detect_articulation(
    tracks: Tracks | np.ndarray,
    labels: np.ndarray,
    *,
    parts: tuple[int, int] | None = None,
    rank: int = 4,
    angle_tolerance: float = 0.02,
) -> Articulation:
    """Detect a joint or an axis between two rigid parts from their trajectories.

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Complete trajectories (uncentered: the shared translation is what a
        joint adds to both subspaces).
    labels : ndarray of shape (N,), int
        Part of each trajectory.
    parts : (int, int) or None
        The two labels to compare; required when `labels` has more than two.
    rank : int, default 4
        Dimension of each part's motion subspace (4 for a rigid body under an
        affine camera).
    angle_tolerance : float, default 0.02
        Principal angles (radians) below this count as shared directions.

    Returns
    -------
    Articulation

    Raises
    ------
    ValueError
        On incomplete data, mismatched labels or unknown parts.
    """
    w = measurement_matrix(tracks)
    require_complete(w, "detect_articulation")
    lab = np.asarray(labels)
    if lab.shape != (w.shape[1],) or not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(f"labels must be ({w.shape[1]},) integers; got {lab.shape} {lab.dtype}")
    present = [int(v) for v in np.unique(lab) if v >= 0]
    if parts is None:
        if len(present) != 2:
            raise ValueError(f"labels must have exactly 2 parts when parts is None; got {present}")
        parts = (present[0], present[1])
    for p in parts:
        if int(p) not in present:
            raise ValueError(f"parts must be labels present in labels {present}; got {p}")
    if not angle_tolerance > 0:
        raise ValueError(f"angle_tolerance must be > 0; got {angle_tolerance}")
    bases, ranks = [], []
    for p in parts:
        wp = w[:, lab == p]
        r = int(min(rank, *wp.shape))
        if r < rank:
            return Articulation(
                "independent",
                0,
                np.zeros(0),
                (0, 0),
                message=f"part {p} has {wp.shape[1]} trajectories in {wp.shape[0] // 2} frames; "
                f"need at least {rank} of each",
            )
        u, _, _ = np.linalg.svd(wp, full_matrices=False)
        bases.append(u[:, :r])
        ranks.append(r)
    angles = linalg.subspace_angles(bases[0], bases[1])[::-1]  # increasing
    dim = int(np.sum(angles < angle_tolerance))
    kind = _KINDS.get(dim, "same")
    direction = None
    if 0 < dim:
        # the shared directions: principal vectors of the smallest angles
        a, _, _ = np.linalg.svd(bases[0].T @ bases[1])
        vec = bases[0] @ a[:, 0]
        direction = vec / np.linalg.norm(vec)
    return Articulation(kind, dim, angles, (ranks[0], ranks[1]), direction)
