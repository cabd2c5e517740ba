"""Hopkins 155 motion-segmentation sequences and trajectory files.

A Hopkins 155 sequence [1]_ is a MATLAB file ``<name>_truth.mat`` holding the
homogeneous image points ``x`` (3 x P x F, normalized by the intrinsics), the
same points in pixels ``y`` and the ground-truth motion label ``s`` (P x 1,
values 1..k) of every trajectory. `read_hopkins` turns one into `Tracks` plus
0-based labels, `to_hopkins` / `save_hopkins` write tracks in that layout and
`from_hopkins` / `load_hopkins` read them back in pixels; `read_trajectories` reads
either a Hopkins file or the tracks ``.npz`` layout (`motion4d.io.tracks`).

References
----------
.. [1] R. Tron and R. Vidal, "A Benchmark for the Comparison of 3-D Motion
   Segmentation Algorithms", CVPR 2007.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from motion4d.io.atomic import atomic_path
from motion4d.io.tracks import check_labels, check_tracks, complete_tracks, load_tracks
from motion4d.types import Tracks

__all__ = [
    "HopkinsSequence",
    "find_trajectory_files",
    "from_hopkins",
    "load_hopkins",
    "read_hopkins",
    "read_trajectories",
    "save_hopkins",
    "to_hopkins",
]

_COORDINATES = ("normalized", "pixels")


@dataclass(frozen=True)
class HopkinsSequence:
    """One Hopkins 155 sequence.

    Parameters
    ----------
    name : str
        Sequence name (the file name without ``_truth.mat``).
    tracks : Tracks
        The P trajectories through F frames (all visible in Hopkins 155).
    labels : ndarray of shape (P,), int64, or None
        Ground-truth motion of each trajectory, 0-based; None when the file has no ``s``.
    K : ndarray of shape (3, 3), float64, or None
        The normalization matrix (pixels = K @ normalized), when stored.
    width, height : int or None
        Frame size in pixels, when stored.
    coordinates : {"normalized", "pixels"}
        Which of ``x`` or ``y`` the tracks hold.
    """

    name: str
    tracks: Tracks
    labels: np.ndarray | None
    K: np.ndarray | None
    width: int | None
    height: int | None
    coordinates: str

    @property
    def num_motions(self) -> int | None:
        """Number of ground-truth motions k (None without labels)."""
        return None if self.labels is None else int(self.labels.max()) + 1

    def measurement_matrix(self) -> np.ndarray:
        """Return the 2F x P measurement matrix (rows x1, y1, x2, y2, ...), float64."""
        return self.tracks.to_measurement_matrix()


def _scalar(value: object) -> int | None:
    arr = np.asarray(value)
    if arr.size != 1 or not np.issubdtype(arr.dtype, np.number):
        return None
    return int(arr.reshape(-1)[0])


def read_hopkins(
    path: str | os.PathLike[str], *, coordinates: str = "normalized"
) -> HopkinsSequence:
    """Read a Hopkins 155 ``_truth.mat`` file.

    Parameters
    ----------
    path : path-like
        The MATLAB (v5/v6) file.
    coordinates : {"normalized", "pixels"}, default "normalized"
        Use the normalized points ``x`` (the benchmark's convention, as in the
        SSC reference code) or the pixel points ``y``.

    Returns
    -------
    HopkinsSequence

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    ValueError
        If the file is not a readable MAT file, lacks the point variable, or
        holds arrays of the wrong shape or non-finite points.
    """
    if coordinates not in _COORDINATES:
        raise ValueError(f"coordinates must be 'normalized' or 'pixels'; got {coordinates!r}")
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"Hopkins file not found: {str(p)!r}")
    data = _load_mat(p)
    var = "x" if coordinates == "normalized" else "y"
    if var not in data:
        raise ValueError(f"{str(p)!r} has no variable {var!r} (the 3 x P x F point array)")
    x = np.asarray(data[var])
    if x.dtype == object or not np.issubdtype(x.dtype, np.number):
        raise ValueError(f"{str(p)!r}: {var!r} must be numeric; got dtype {x.dtype}")
    if x.ndim == 2 and x.shape[0] == 3:  # a single frame is squeezed by MATLAB
        x = x[:, :, None]
    if x.ndim != 3 or x.shape[0] not in (2, 3) or x.shape[1] < 1 or x.shape[2] < 1:
        raise ValueError(f"{str(p)!r}: {var!r} must have shape (3, P, F); got {x.shape}")
    x = x.astype(np.float64)
    if x.shape[0] == 3:
        w = x[2]
        if not np.isfinite(w).all() or np.any(np.abs(w) < 1e-12):
            raise ValueError(f"{str(p)!r}: the third row of {var!r} must be finite and nonzero")
        xy = x[:2] / w
    else:
        xy = x
    if not np.isfinite(xy).all():
        raise ValueError(f"{str(p)!r}: {var!r} contains NaN or infinite points")
    if np.abs(xy).max() > np.finfo(np.float32).max:
        raise ValueError(f"{str(p)!r}: {var!r} holds points beyond the float32 range")
    points = xy.transpose(2, 1, 0)  # (F, P, 2)
    tracks = Tracks(points.astype(np.float32), np.ones(points.shape[:2], dtype=bool))
    labels = None
    if "s" in data:
        s = np.asarray(data["s"])
        if not np.issubdtype(s.dtype, np.number) or s.size != points.shape[1]:
            raise ValueError(
                f"{str(p)!r}: 's' must hold one label per point ({points.shape[1]}); "
                f"got shape {s.shape}"
            )
        s = s.reshape(-1).astype(np.float64)
        if not np.isfinite(s).all() or np.any(s != np.round(s)) or s.min() < 1:
            raise ValueError(f"{str(p)!r}: 's' must hold integer labels 1..k")
        _, labels = np.unique(s.astype(np.int64), return_inverse=True)
        labels = labels.astype(np.int64).reshape(-1)
    k = None
    if "K" in data:
        km = np.asarray(data["K"])
        if km.shape == (3, 3) and np.issubdtype(km.dtype, np.number):
            k = km.astype(np.float64)
    name = p.name[: -len("_truth.mat")] if p.name.endswith("_truth.mat") else p.stem
    return HopkinsSequence(
        name=name,
        tracks=tracks,
        labels=labels,
        K=k,
        width=_scalar(data.get("width")),
        height=_scalar(data.get("height")),
        coordinates=coordinates,
    )


def read_trajectories(
    path: str | os.PathLike[str], *, coordinates: str = "normalized"
) -> tuple[Tracks, np.ndarray | None]:
    """Read trajectories from a Hopkins ``.mat`` file or a tracks ``.npz`` file.

    Parameters
    ----------
    path : path-like
        A ``.mat`` file in the Hopkins 155 layout, or an ``.npz`` with ``points``
        (F, N, 2) float (NaN where invisible), optional ``visible`` (F, N) bool and
        optional ``labels`` (N,) int.
    coordinates : {"normalized", "pixels"}, default "normalized"
        For ``.mat`` files, see `read_hopkins`.

    Returns
    -------
    tracks : Tracks
    labels : ndarray of shape (N,), int64, or None
        Ground-truth labels when the file stores them (0-based for Hopkins files).

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    ValueError
        If the suffix is neither ``.mat`` nor ``.npz`` or the file is malformed.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"trajectory file not found: {str(p)!r}")
    suffix = p.suffix.lower()
    if suffix == ".mat":
        seq = read_hopkins(p, coordinates=coordinates)
        return seq.tracks, seq.labels
    if suffix == ".npz":
        return load_tracks(p, return_labels=True)
    raise ValueError(f"path must be a .mat or .npz trajectory file; got {str(p)!r}")


def find_trajectory_files(root: str | os.PathLike[str]) -> list[Path]:
    """List the trajectory files (``.mat``, ``.npz``) under `root`, recursively and sorted.

    Parameters
    ----------
    root : path-like
        A directory (searched recursively) or a single file (returned as is).

    Returns
    -------
    list of Path

    Raises
    ------
    FileNotFoundError
        If `root` does not exist.
    """
    r = Path(root)
    if r.is_file():
        return [r]
    if not r.is_dir():
        raise FileNotFoundError(f"input not found: {str(r)!r}")
    return sorted(f for f in r.rglob("*") if f.is_file() and f.suffix.lower() in (".mat", ".npz"))


def to_hopkins(
    tracks: Tracks,
    labels: np.ndarray | None = None,
    *,
    K: np.ndarray | None = None,
    complete_only: bool = False,
    width: int | None = None,
    height: int | None = None,
) -> dict[str, np.ndarray]:
    """Convert tracks to the arrays of a Hopkins 155 ``_truth.mat`` file.

    Parameters
    ----------
    tracks : Tracks
        Pixel trajectories.
    labels : ndarray of shape (N,), int, optional
        0-based motion labels (written 1-based as ``s``); all zeros by default.
    K : ndarray of shape (3, 3), optional
        Intrinsics; ``x = K^-1 y``. The identity by default.
    complete_only : bool, default False
        Keep only the trajectories visible in every frame (Hopkins has no
        missing data); otherwise incomplete tracks are an error.
    width, height : int, optional
        Frame size, stored when given.

    Returns
    -------
    dict
        ``x`` and ``y`` (3, P, F) float64, ``s`` (P, 1) float64, ``K`` (3, 3) and
        optionally ``width``, ``height``.

    Raises
    ------
    ValueError
        If some trajectories are incomplete (and `complete_only` is False), none is
        complete, labels are negative or K is not invertible.
    """
    tracks = check_tracks(tracks)
    lab = check_labels(labels, tracks.num_points)
    keep = complete_tracks(tracks)
    if len(keep) < tracks.num_points and not complete_only:
        raise ValueError(
            f"tracks must be visible in every frame for the Hopkins layout; "
            f"{tracks.num_points - len(keep)} of {tracks.num_points} are not "
            "(use complete_only=True to drop them)"
        )
    if len(keep) == 0:
        raise ValueError("no trajectory is visible in every frame")
    if lab is None:
        lab = np.zeros(tracks.num_points, np.int64)
    if lab.min() < 0:
        raise ValueError("labels must be >= 0 for the Hopkins layout (no outliers)")
    k = np.eye(3) if K is None else np.asarray(K, dtype=np.float64)
    if k.shape != (3, 3) or not np.isfinite(k).all() or abs(np.linalg.det(k)) < 1e-12:
        raise ValueError(f"K must be an invertible (3, 3) matrix; got shape {k.shape}")
    pts = tracks.points[:, keep].astype(np.float64)  # (F, P, 2)
    y = np.concatenate([pts, np.ones((*pts.shape[:2], 1))], axis=2).transpose(2, 1, 0)
    x = np.einsum("ij,jpf->ipf", np.linalg.inv(k), y)
    x = x / x[2:3]
    out = {"x": x, "y": y, "s": (lab[keep] + 1).astype(np.float64)[:, None], "K": k}
    if width is not None:
        out["width"] = np.array([[int(width)]], np.float64)
    if height is not None:
        out["height"] = np.array([[int(height)]], np.float64)
    return out


def from_hopkins(data: dict[str, np.ndarray]) -> tuple[Tracks, np.ndarray | None]:
    """Tracks (pixels, from ``y``) and 0-based labels from Hopkins arrays (see `to_hopkins`).

    Raises
    ------
    ValueError
        If ``y`` is missing or not a (3, P, F) array with a nonzero third row.
    """
    if "y" not in data:
        raise ValueError("Hopkins data must hold 'y' (3, P, F pixel points)")
    y = np.asarray(data["y"])
    if y.dtype == object or not np.issubdtype(y.dtype, np.number):
        raise ValueError(f"'y' must be numeric; got dtype {y.dtype}")
    if y.ndim == 2 and y.shape[0] == 3:
        y = y[:, :, None]
    if y.ndim != 3 or y.shape[0] != 3:
        raise ValueError(f"'y' must have shape (3, P, F); got {y.shape}")
    w = y[2].astype(np.float64)
    if not np.isfinite(w).all() or np.any(np.abs(w) < 1e-12):
        raise ValueError("the third row of 'y' must be finite and nonzero")
    pts = (y[:2] / w).transpose(2, 1, 0)
    if not np.isfinite(pts).all():
        raise ValueError("'y' contains NaN or infinite points")
    tracks = Tracks(pts.astype(np.float32), np.ones(pts.shape[:2], bool))
    labels = None
    if "s" in data:
        s = np.asarray(data["s"], dtype=np.float64).reshape(-1)
        if s.size != tracks.num_points or np.any(s != np.round(s)) or s.min() < 1:
            raise ValueError("'s' must hold one integer label >= 1 per trajectory")
        labels = s.astype(np.int64) - 1
    return tracks, labels


def _load_mat(p: Path) -> dict:
    """The variables of a MAT-file: the numpy reader first, ``scipy.io.loadmat`` otherwise.

    `motion4d.io.matv5` decodes the numeric level-5 files of Hopkins 155 without
    importing scipy (a quarter of a one-file `segment-tracks` call); any file it does
    not decode goes to scipy, which reads every MAT-file version.
    """
    from motion4d.io.matv5 import read_numeric_mat

    try:
        return read_numeric_mat(str(p))
    except Exception:  # any file it does not decode: scipy decides
        pass
    from scipy import io as sio

    try:
        return sio.loadmat(str(p))
    except Exception as err:  # scipy raises many types on corrupt files
        raise ValueError(f"{str(p)!r} is not a readable MAT file: {err}") from None


def save_hopkins(
    path: str | os.PathLike[str],
    tracks: Tracks,
    labels: np.ndarray | None = None,
    **options: object,
) -> Path:
    """Write tracks as a Hopkins 155 ``.mat`` file, atomically (options of `to_hopkins`).

    Raises
    ------
    ValueError
        If `path` does not end in ``.mat`` or `to_hopkins` rejects the tracks.
    """
    from scipy import io as sio

    p = Path(path)
    if p.suffix.lower() != ".mat":
        raise ValueError(f"Hopkins output must be a .mat path; got {str(p)!r}")
    data = to_hopkins(tracks, labels, **options)
    with atomic_path(p, "hopkins") as tmp:
        sio.savemat(str(tmp), data)
    return p


def load_hopkins(path: str | os.PathLike[str]) -> tuple[Tracks, np.ndarray | None]:
    """Read pixel trajectories and 0-based labels from a Hopkins 155 ``.mat`` file.

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    ValueError
        If the file is not a readable MAT file in the Hopkins layout.
    """
    seq = read_hopkins(path, coordinates="pixels")
    return seq.tracks, seq.labels
