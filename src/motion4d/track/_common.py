"""Helpers shared by the frame-by-frame trackers (KLT, particles, descriptor matching)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import fields, replace
from typing import Any, TypeVar

import numpy as np

from motion4d._validate import check_image
from motion4d.types import Tracks

P = TypeVar("P")


def resolve_params(params: P | None, default: type[P], options: dict, what: str) -> P:
    """`params` (or ``default()``) with the keyword `options` applied to its fields.

    Raises TypeError when `params` is not a `default` or an option is not one of its
    fields (`what` names the tracker in the message).
    """
    p = default() if params is None else params
    if not isinstance(p, default):
        raise TypeError(f"params must be a {default.__name__}; got {type(p).__name__}")
    if options:
        known = {f.name for f in fields(default)}
        bad = sorted(set(options) - known)
        if bad:
            raise TypeError(f"unknown {what} option(s) {bad}; known: {sorted(known)}")
        p = replace(p, **options)
    return p


def history_to_tracks(
    history: list[tuple[np.ndarray, np.ndarray]], num_points: int, *, min_length: int = 1
) -> Tracks:
    """Tracks from per-frame (ids, positions); ids seen in fewer than `min_length` frames go."""
    counts = np.zeros(num_points, np.int64)
    for ids, _ in history:
        counts[ids] += 1
    kept = np.flatnonzero(counts >= max(int(min_length), 1))
    column = np.full(num_points, -1, np.int64)
    column[kept] = np.arange(len(kept))
    f = len(history)
    pts = np.full((f, len(kept), 2), np.nan, np.float32)
    vis = np.zeros((f, len(kept)), bool)
    for t, (ids, pos) in enumerate(history):
        col = column[ids]
        sel = col >= 0
        pts[t, col[sel]] = pos[sel]
        vis[t, col[sel]] = True
    return Tracks(pts, vis)


class StreamingTracker:
    """What every frame-by-frame tracker shares: frame checks, ids, history -> `Tracks`.

    A subclass calls `_check_next` on each frame given to its ``update``, `_new_ids`
    for the features it starts, `_record` once per frame with the ids and positions
    tracked in it, and gets `tracks` from that history.

    Attributes
    ----------
    num_frames : int
        Frames seen so far.
    """

    #: Shortest trajectory `tracks` keeps by default.
    min_length = 1

    def __init__(self) -> None:
        self.num_frames = 0
        self._shape: tuple[int, ...] | None = None
        self._next_id = 0
        self._history: list[tuple[np.ndarray, np.ndarray]] = []

    def _check_next(self, frame: object) -> np.ndarray:
        """The next frame as a gray float image; its size must be the first frame's."""
        img = check_frame(frame, self._shape, self.num_frames)
        if self._shape is None:
            self._shape = img.shape
        return img

    def _new_ids(self, count: int) -> np.ndarray:
        """`count` fresh track ids."""
        ids = np.arange(self._next_id, self._next_id + int(count), dtype=np.int64)
        self._next_id += int(count)
        return ids

    def _record(self, ids: np.ndarray, points: np.ndarray) -> None:
        """Close the frame: the ids and (x, y) positions tracked in it."""
        self._history.append((np.array(ids, np.int64), np.asarray(points, np.float32)))
        self.num_frames += 1

    def tracks(self, *, min_length: int | None = None) -> Tracks:
        """Trajectories so far, one column per id seen in at least `min_length` frames.

        Returns
        -------
        Tracks
            F = `num_frames` frames; NaN / not visible before a track's birth and after
            its end.
        """
        length = self.min_length if min_length is None else min_length
        return history_to_tracks(self._history, self._next_id, min_length=length)


def check_frame(frame: object, shape: tuple[int, ...] | None, index: int) -> np.ndarray:
    """Gray float frame `index` of a sequence, which must have `shape` (the first's) if given."""
    img = check_image(frame, "frame", gray=True, min_size=8)
    if shape is not None and img.shape != shape:
        raise ValueError(
            f"frame {index} has size {img.shape[1]}x{img.shape[0]}; "
            f"the first frame was {shape[1]}x{shape[0]}"
        )
    return img


def feed_frames(tracker: Any, frames: Iterable[np.ndarray]) -> Any:
    """Feed every frame to `tracker.update`; raise unless it saw at least two. Returns it."""
    for frame in frames:
        tracker.update(frame)
    if tracker.num_frames < 2:
        raise ValueError(f"frames must hold at least 2 frames; got {tracker.num_frames}")
    return tracker
