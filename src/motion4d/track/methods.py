"""The registry of tracking methods (`motion4d.track.METHODS`) and `track_video`.

Each entry's function is a factory: ``function(**options)`` builds a streaming tracker
(``update(frame)`` per frame, then ``tracks()``). Registration order is listing order and
the first entry is the default.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from functools import partial

import numpy as np

from motion4d._registry import Registry
from motion4d.track.klt import KLTTracker
from motion4d.track.matching import DescriptorTracker
from motion4d.track.particles import ParticleTracker
from motion4d.types import Tracks

__all__ = ["METHODS", "track_video"]

METHODS: Registry[Callable[..., object]] = Registry("tracking method")
"""Registered tracking methods in listing order; the first one is the default."""

METHODS.register(
    "klt",
    KLTTracker,
    summary="KLT (Shi-Tomasi 1994): pyramidal LK, affine consistency and forward-backward checks",
)
METHODS.register(
    "particles",
    ParticleTracker,
    summary="particle video (Sand-Teller 2006): dense tracks along optical flow",
)
METHODS.register(
    "sift",
    partial(DescriptorTracker, method="sift"),
    summary="SIFT matches (Lowe 2004), ratio test, mutual check, sequential RANSAC",
)
METHODS.register(
    "orb",
    partial(DescriptorTracker, method="orb"),
    summary="ORB matches (Rublee et al. 2011), Hamming ratio test, sequential RANSAC",
)
METHODS.register(
    "mser",
    partial(DescriptorTracker, method="mser"),
    summary="MSER regions (Matas et al. 2002) with SIFT descriptors, sequential RANSAC",
)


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
    tracker = METHODS.get(method).function(**options)
    count = 0
    for frame in frames:
        tracker.update(frame)
        count += 1
    if count < 2:
        raise ValueError(f"frames must hold at least 2 frames; got {count}")
    return tracker.tracks()
