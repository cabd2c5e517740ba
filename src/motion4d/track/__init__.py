"""Sparse and dense point tracking: corners, KLT, descriptor matching and particle video.

`METHODS` maps each tracking method name to a `TrackMethod` whose ``tracker``
factory builds a streaming tracker (``update(frame)`` per frame, then
``tracks()``); `track_video` runs one over a whole sequence. The first entry
is the default.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import partial

import numpy as np

from motion4d.io.hopkins import from_hopkins, load_hopkins, save_hopkins, to_hopkins
from motion4d.io.tracks import complete_tracks, load_tracks, save_tracks
from motion4d.track.corners import (
    CORNER_METHODS,
    detect_corners,
    harris_response,
    min_eigenvalue_response,
    non_max_suppression,
    refine_corners,
    structure_tensor,
)
from motion4d.track.klt import STATUS_NAMES, KLTParams, KLTTracker, track_klt
from motion4d.track.matching import (
    DESCRIPTOR_METHODS,
    VERIFY_MODELS,
    DescriptorTracker,
    Features,
    MatchResult,
    detect_features,
    match_descriptors,
    match_features,
    track_descriptors,
)
from motion4d.track.overlay import draw_tracks, track_colors, write_overlay
from motion4d.track.particles import ParticleParams, ParticleTracker, track_particles
from motion4d.types import Tracks


@dataclass(frozen=True)
class TrackMethod:
    """A registered tracking method.

    Attributes
    ----------
    name : str
        Registry key, as typed on the CLI (``--method NAME``).
    tracker : callable
        ``tracker(**options)`` returns a streaming tracker with ``update(frame)``
        and ``tracks()``.
    summary : str
        One line for listings.
    """

    name: str
    tracker: Callable[..., object]
    summary: str


METHODS: dict[str, TrackMethod] = {
    m.name: m
    for m in (
        TrackMethod(
            "klt",
            KLTTracker,
            "KLT (Shi-Tomasi 1994): pyramidal LK, affine consistency and forward-backward checks",
        ),
        TrackMethod(
            "particles",
            ParticleTracker,
            "particle video (Sand-Teller 2006): dense tracks along optical flow",
        ),
        TrackMethod(
            "sift",
            partial(DescriptorTracker, method="sift"),
            "SIFT matches (Lowe 2004), ratio test, mutual check, sequential RANSAC",
        ),
        TrackMethod(
            "orb",
            partial(DescriptorTracker, method="orb"),
            "ORB matches (Rublee et al. 2011), Hamming ratio test, sequential RANSAC",
        ),
        TrackMethod(
            "mser",
            partial(DescriptorTracker, method="mser"),
            "MSER regions (Matas et al. 2002) with SIFT descriptors, sequential RANSAC",
        ),
    )
}
"""Registered tracking methods in listing order; the first one is the default."""


def track_video(
    frames: Iterable[np.ndarray], *, method: str | None = None, **options: object
) -> Tracks:
    """Track points through a video with a registered method.

    Parameters
    ----------
    frames : iterable of ndarray of shape (H, W) or (H, W, 3)
        The video (an array (T, H, W[, 3]), a list or a `motion4d.io.VideoReader`).
    method : str, optional
        A key of `METHODS` (default: the first, "klt").
    **options
        Keyword options of the method's tracker.

    Returns
    -------
    Tracks

    Raises
    ------
    ValueError
        If `method` is unknown, there are fewer than two frames or they change size.
    """
    name = next(iter(METHODS)) if method is None else method
    if name not in METHODS:
        raise ValueError(f"unknown tracking method {name!r}; choose one of: {', '.join(METHODS)}")
    tracker = METHODS[name].tracker(**options)
    count = 0
    for frame in frames:
        tracker.update(frame)
        count += 1
    if count < 2:
        raise ValueError(f"frames must hold at least 2 frames; got {count}")
    return tracker.tracks()


__all__ = [
    "CORNER_METHODS",
    "DESCRIPTOR_METHODS",
    "METHODS",
    "STATUS_NAMES",
    "VERIFY_MODELS",
    "DescriptorTracker",
    "Features",
    "KLTParams",
    "KLTTracker",
    "MatchResult",
    "ParticleParams",
    "ParticleTracker",
    "TrackMethod",
    "complete_tracks",
    "detect_corners",
    "detect_features",
    "draw_tracks",
    "from_hopkins",
    "harris_response",
    "load_hopkins",
    "load_tracks",
    "match_descriptors",
    "match_features",
    "min_eigenvalue_response",
    "non_max_suppression",
    "refine_corners",
    "save_hopkins",
    "save_tracks",
    "structure_tensor",
    "to_hopkins",
    "track_colors",
    "track_descriptors",
    "track_klt",
    "track_particles",
    "track_video",
    "write_overlay",
]
