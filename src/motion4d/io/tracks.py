"""Tracks on disk: the motion4d ``.npz`` layout (the Hopkins 155 layout is in `hopkins`).

The ``.npz`` file holds ``points`` (F, N, 2) float32, NaN where a point is not
visible, ``visible`` (F, N) bool and, optionally, ``labels`` (N,) int64. The
measurement-matrix conversion is `motion4d.types.Tracks.to_measurement_matrix`.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from motion4d.io.atomic import atomic_path
from motion4d.types import Tracks

__all__ = ["check_labels", "check_tracks", "complete_tracks", "load_tracks", "save_tracks"]


def check_tracks(tracks: object) -> Tracks:
    """`tracks` itself when it is a `Tracks`; TypeError otherwise."""
    if not isinstance(tracks, Tracks):
        raise TypeError(f"tracks must be a motion4d.types.Tracks; got {type(tracks).__name__}")
    return tracks


def check_labels(labels: object | None, n: int) -> np.ndarray | None:
    """Labels as (n,) int64 (None stays None); ValueError on a wrong shape or dtype."""
    if labels is None:
        return None
    lab = np.asarray(labels)
    if lab.shape != (n,) or not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(
            f"labels must be ({n},) integers; got shape {lab.shape}, dtype {lab.dtype}"
        )
    return lab.astype(np.int64)


def save_tracks(
    path: str | os.PathLike[str], tracks: Tracks, *, labels: np.ndarray | None = None
) -> Path:
    """Write `tracks` (and optional labels) to an ``.npz`` file, atomically.

    Parameters
    ----------
    path : path-like
        Output file ending in ``.npz``; its directory must exist.
    tracks : Tracks
    labels : ndarray of shape (N,), int, optional
        A label per trajectory (e.g. a motion segmentation; -1 = outlier).

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    ValueError
        If `path` does not end in ``.npz`` or the labels do not fit the tracks.
    """
    tracks = check_tracks(tracks)
    p = Path(path)
    if p.suffix.lower() != ".npz":
        raise ValueError(f"tracks output must be an .npz path; got {str(p)!r}")
    lab = check_labels(labels, tracks.num_points)
    arrays = {"points": tracks.points.astype(np.float32), "visible": tracks.visible}
    if lab is not None:
        arrays["labels"] = lab
    with atomic_path(p, "tracks") as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return p


def load_tracks(
    path: str | os.PathLike[str], *, return_labels: bool = False
) -> Tracks | tuple[Tracks, np.ndarray | None]:
    """Read tracks written by `save_tracks` (or any npz with the same arrays).

    Parameters
    ----------
    path : path-like
        An ``.npz`` file with ``points`` (F, N, 2) float and ``visible`` (F, N)
        bool (``visible`` defaults to the finite points), optionally ``labels``.
    return_labels : bool, default False
        Also return the labels (None when the file has none).

    Returns
    -------
    Tracks, or (Tracks, labels)

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    ValueError
        If the file is not a readable npz, lacks ``points``, or holds arrays of
        the wrong dtype or of shapes that disagree.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"tracks file not found: {str(p)!r}")
    try:
        with (
            open(str(p), "rb") as fh,
            np.load(fh, allow_pickle=False) as npz,
        ):
            files = set(npz.files)
            points = np.asarray(npz["points"]) if "points" in files else None
            visible = np.asarray(npz["visible"]) if "visible" in files else None
            labels = np.asarray(npz["labels"]) if "labels" in files else None
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as err:
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{str(p)!r} is not a readable tracks file: {msg}") from None
    if points is None:
        raise ValueError(f"{str(p)!r} has no array 'points' (F, N, 2)")
    if not np.issubdtype(points.dtype, np.floating):
        raise ValueError(f"{str(p)!r}: 'points' must be a float array; got dtype {points.dtype}")
    if points.ndim != 3 or points.shape[2] != 2:
        raise ValueError(f"{str(p)!r}: 'points' must have shape (F, N, 2); got {points.shape}")
    if visible is None:
        visible = np.isfinite(points).all(axis=2)
    if visible.dtype != np.bool_:
        raise ValueError(f"{str(p)!r}: 'visible' must be a bool array; got dtype {visible.dtype}")
    if visible.shape != points.shape[:2]:
        raise ValueError(
            f"{str(p)!r}: 'visible' has shape {visible.shape} but 'points' has {points.shape}"
        )
    try:
        tracks = Tracks(points, visible)
        lab = check_labels(labels, tracks.num_points)
    except ValueError as err:
        raise ValueError(f"{str(p)!r}: {err}") from None
    return (tracks, lab) if return_labels else tracks


def complete_tracks(tracks: Tracks) -> np.ndarray:
    """Indices of the trajectories visible in every frame, (K,) int64."""
    tracks = check_tracks(tracks)
    return np.flatnonzero(tracks.visible.all(axis=0)).astype(np.int64)
