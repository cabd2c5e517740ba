"""Local Subspace Affinity (LSA) of Yan and Pollefeys [1]_.

The trajectories are projected onto their first r principal directions and
onto the unit sphere of R^r; a local subspace of dimension d is fitted to each
point and its nearest neighbours (by angle), and two points are similar when
their local subspaces are: A_ij = exp(-sum_m sin^2 theta_m), with theta_m the
principal angles between the local subspaces. The affinity is split by
spectral clustering.

References
----------
.. [1] J. Yan and M. Pollefeys, "A General Framework for Motion Segmentation:
   Independent, Articulated, Rigid, Non-rigid, Degenerate and Non-degenerate",
   ECCV 2006.
"""

from __future__ import annotations

import numpy as np

from motion4d.segment.subspace import SegmentationResult, prepare_complete, spectral_labels
from motion4d.types import Tracks

__all__ = ["local_subspace_affinity", "segment_lsa"]


def local_subspace_affinity(
    w: np.ndarray, *, rank: int, local_dim: int = 4, num_neighbors: int = 8
) -> np.ndarray:
    """The LSA affinity matrix of the columns of `w` [1]_.

    Parameters
    ----------
    w : ndarray of shape (D, N)
        Complete trajectories as columns.
    rank : int
        Dimension r of the global projection (r = 4k for k affine motions).
    local_dim : int, default 4
        Dimension d of each local subspace (4 for an affine rigid motion).
    num_neighbors : int, default 8
        Number of nearest neighbours used to fit each local subspace.

    Returns
    -------
    ndarray of shape (N, N), float64
        exp(-sum_m sin^2 theta_m), zero diagonal.
    """
    n = w.shape[1]
    r = int(min(rank, *w.shape))
    _, _, vt = np.linalg.svd(w, full_matrices=False)
    x = vt[:r].T  # (N, r): coordinates on the principal directions (up to scale)
    norms = np.linalg.norm(x, axis=1, keepdims=True)
    x = x / np.where(norms > 1e-300, norms, 1.0)
    d = int(min(local_dim, r))
    nn = int(min(max(num_neighbors, d), n - 1))
    # angular distance on the sphere (antipodal points span the same line)
    cos = np.clip(np.abs(x @ x.T), 0.0, 1.0)
    np.fill_diagonal(cos, np.inf)
    neighbors = np.argsort(-cos, axis=1)[:, :nn]  # self sorted first; skip below
    bases = np.empty((n, r, d))
    for i in range(n):
        idx = np.concatenate([[i], neighbors[i][neighbors[i] != i][:nn]])
        u, _, _ = np.linalg.svd(x[idx].T, full_matrices=False)
        bases[i] = u[:, :d]
    overlap = np.einsum("ira,jrb->ijab", bases, bases)
    sin2 = d - np.einsum("ijab,ijab->ij", overlap, overlap)
    a = np.exp(-np.maximum(sin2, 0.0))
    np.fill_diagonal(a, 0.0)
    return a


def segment_lsa(
    tracks: Tracks | np.ndarray,
    num_motions: int | None = None,
    *,
    local_dim: int = 4,
    num_neighbors: int = 8,
    rank: int | None = None,
    rng: int | np.random.Generator | None = None,
) -> SegmentationResult:
    """Segment trajectories by Local Subspace Affinity [1]_.

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Complete trajectories.
    num_motions : int or None
        Number of motions k; estimated with `estimate_num_motions` when None.
    local_dim : int, default 4
        Local subspace dimension d.
    num_neighbors : int, default 8
        Neighbours per local subspace.
    rank : int or None
        Global projection dimension; 4k (capped by the data size) when None.
    rng : int, Generator or None
        Seeds spectral clustering's k-means.

    Returns
    -------
    SegmentationResult

    Raises
    ------
    ValueError
        If trajectories are incomplete or arguments are out of range.
    """
    if local_dim < 1 or num_neighbors < 1:
        raise ValueError(
            f"local_dim and num_neighbors must be >= 1; got {local_dim}, {num_neighbors}"
        )
    w, k, gen = prepare_complete(tracks, num_motions, "lsa", rng)
    n = w.shape[1]
    if k == 1:
        return SegmentationResult(np.zeros(n, dtype=np.int64), 1, "lsa")
    r = int(min(4 * k if rank is None else rank, *w.shape))
    a = local_subspace_affinity(w, rank=r, local_dim=local_dim, num_neighbors=num_neighbors)
    labels, _ = spectral_labels(a, k, gen)
    return SegmentationResult(labels, k, "lsa", affinity=a, rank=r)
