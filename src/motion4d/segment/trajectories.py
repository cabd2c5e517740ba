"""Motion segmentation of feature trajectories: the `METHODS` registry and `segment_tracks`.

Every method is called as ``function(tracks, num_motions=None, *, rng=None, **options) ->
SegmentationResult`` on `Tracks` or a 2F x N measurement matrix; the default, ``"ssc"``
(Sparse Subspace Clustering, see `motion4d.segment.ssc`), comes first: the most accurate
here on Hopkins 155 with or without the number of motions given. `SubspaceSegmenter` is
the scikit-learn style estimator around the registry.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from motion4d._registry import Registry
from motion4d.segment.lsa import segment_lsa
from motion4d.segment.ransac import segment_ransac
from motion4d.segment.ssc import segment_ssc
from motion4d.segment.subspace import (
    SegmentationResult,
    segment_costeira_kanade,
    segment_kmeans,
    segment_rsim,
    segment_sim,
)
from motion4d.types import Tracks

__all__ = ["METHODS", "SubspaceSegmenter", "segment_tracks"]

METHODS: Registry[Callable[..., SegmentationResult]] = Registry("trajectory segmentation method")
"""Trajectory segmentation methods by name, the default first."""

METHODS.register("ssc", segment_ssc, summary="Sparse Subspace Clustering (Elhamifar & Vidal 2013)")
METHODS.register(
    "rsim",
    segment_rsim,
    summary="robust shape interaction matrix (Ji, Salzmann & Li 2015)",
)
METHODS.register("lsa", segment_lsa, summary="local subspace affinity (Yan & Pollefeys 2006)")
METHODS.register("ransac", segment_ransac, summary="sequential RANSAC of affine motion subspaces")
METHODS.register(
    "sim",
    segment_sim,
    summary="shape interaction matrix at rank 4k, spectral clustering (naive baseline)",
)
METHODS.register(
    "costeira-kanade",
    segment_costeira_kanade,
    summary="Costeira-Kanade multibody factorization (1998)",
)
METHODS.register("kmeans", segment_kmeans, summary="k-means of the trajectories (naive baseline)")


def segment_tracks(
    tracks: Tracks | np.ndarray,
    *,
    num_motions: int | None = None,
    method: str = "ssc",
    rng: int | np.random.Generator | None = None,
    **options: object,
) -> SegmentationResult:
    """Group trajectories into independently moving objects.

    Parameters
    ----------
    tracks : Tracks or ndarray of shape (2F, N)
        Trajectories or their measurement matrix (NaN where missing; ``"ssc"``
        and ``"rsim"`` accept missing entries, filled by a low-rank completion).
    num_motions : int or None
        Number of motions; estimated from the data when None.
    method : str, default "ssc"
        A key of `METHODS`.
    rng : int, Generator or None
        Random source of the method.
    **options
        Keyword options of the method's function.

    Returns
    -------
    SegmentationResult

    Raises
    ------
    ValueError
        If `method` is unknown, or on invalid input.
    """
    return (
        SubspaceSegmenter(method=method, num_motions=num_motions, rng=rng, **options)
        .fit(tracks)
        .result_
    )


class SubspaceSegmenter:
    """Estimator wrapper around the `METHODS` registry (scikit-learn style).

    Parameters
    ----------
    method : str, default "ssc"
        A key of `METHODS`.
    num_motions : int or None
        Number of motions; estimated when None.
    rng : int, Generator or None
        Random source.
    **options
        Keyword options of the method.

    Attributes
    ----------
    labels_ : ndarray of shape (N,)
        Motion of each trajectory after `fit`.
    affinity_ : ndarray of shape (N, N) or None
    num_motions_ : int
    result_ : SegmentationResult
    """

    def __init__(
        self,
        *,
        method: str = "ssc",
        num_motions: int | None = None,
        rng: int | np.random.Generator | None = None,
        **options: object,
    ) -> None:
        self.method = method
        self.num_motions = num_motions
        self.rng = rng
        self.options = options

    def fit(self, tracks: Tracks | np.ndarray) -> SubspaceSegmenter:
        """Segment `tracks`; returns self."""
        function = METHODS.get(self.method).function
        from threadpoolctl import threadpool_limits

        # the problems are small: BLAS threads only add overhead and contention
        with threadpool_limits(limits=1):
            res = function(tracks, self.num_motions, rng=self.rng, **self.options)
        self.result_ = res
        self.labels_ = res.labels
        self.affinity_ = res.affinity
        self.num_motions_ = res.num_motions
        return self
