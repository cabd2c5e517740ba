"""Disparity files: PFM (Portable Float Map) read / write and scaled 8/16-bit maps.

PFM, as the Middlebury 2014 stereo set stores disparities: a text header ``Pf`` (one
channel) or ``PF`` (three), ``W H``, and a scale whose sign gives the byte order
(negative: little-endian), then float32 rows from the bottom of the image to the top.
Middlebury marks unknown disparities with +inf; NaN is written as is.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from motion4d.io.atomic import atomic_path

__all__ = ["read_disparity", "read_pfm", "write_pfm"]


def read_pfm(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a PFM file.

    Parameters
    ----------
    path : path-like
        The ``.pfm`` file.

    Returns
    -------
    ndarray of shape (H, W) or (H, W, 3), float32
        Top row first.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the header is malformed or the file is truncated.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no such PFM file: {str(p)!r}")
    data = p.read_bytes()
    fields: list[bytes] = []
    pos = 0
    while len(fields) < 4:  # magic, width, height, scale: whitespace-separated tokens
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace():
            pos += 1
        if start == pos:
            raise ValueError(f"{str(p)!r} is not a PFM file (truncated header)")
        fields.append(data[start:pos])
    pos += 1  # the single whitespace byte after the scale
    magic = fields[0]
    if magic not in (b"Pf", b"PF"):
        raise ValueError(f"{str(p)!r} is not a PFM file (magic {magic[:8]!r})")
    try:
        width, height, scale = int(fields[1]), int(fields[2]), float(fields[3])
    except ValueError:
        raise ValueError(f"{str(p)!r} has a malformed PFM header") from None
    if width <= 0 or height <= 0 or scale == 0 or not np.isfinite(scale):
        raise ValueError(
            f"{str(p)!r} has a malformed PFM header ({width} x {height}, scale {scale})"
        )
    channels = 3 if magic == b"PF" else 1
    count = width * height * channels
    if len(data) - pos < 4 * count:
        raise ValueError(f"{str(p)!r} is truncated: {len(data) - pos} bytes for {count} floats")
    dtype = np.dtype("<f4") if scale < 0 else np.dtype(">f4")
    arr = np.frombuffer(data, dtype=dtype, count=count, offset=pos).astype(np.float32)
    shape = (height, width, 3) if channels == 3 else (height, width)
    return np.ascontiguousarray(arr.reshape(shape)[::-1])


def write_pfm(path: str | os.PathLike[str], image: np.ndarray) -> None:
    """Write an (H, W) or (H, W, 3) float map as little-endian PFM, atomically.

    Parameters
    ----------
    path : path-like
        Output file.
    image : ndarray of shape (H, W) or (H, W, 3)
        Values (stored as float32; NaN and inf are kept).

    Raises
    ------
    ValueError
        If `image` has another shape or is not numeric.
    """
    arr = np.asarray(image)
    if not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"image must be numeric; got dtype {arr.dtype}")
    if arr.ndim == 2 and arr.size:
        magic = b"Pf"
    elif arr.ndim == 3 and arr.shape[2] == 3 and arr.size:
        magic = b"PF"
    else:
        raise ValueError(f"image must have shape (H, W) or (H, W, 3); got {arr.shape}")
    h, w = arr.shape[:2]
    body = np.ascontiguousarray(arr[::-1], dtype="<f4").tobytes()
    with atomic_path(path, "PFM output") as tmp:
        Path(tmp).write_bytes(magic + b"\n%d %d\n-1.0\n" % (w, h) + body)


def read_disparity(path: str | os.PathLike[str], *, scale: float | None = None) -> np.ndarray:
    """Read a disparity map: PFM as is, or an 8/16-bit PNG / PGM divided by `scale`.

    Parameters
    ----------
    path : path-like
        ``.pfm``, or an integer image (Middlebury 2001 / 2003 GT, KITTI's 16-bit PNG).
    scale : float or None
        Stored value per pixel of disparity (Middlebury 2001: 8, Tsukuba 16; KITTI 256);
        1 when None. Integer value 0 is "unknown" and becomes NaN.

    Returns
    -------
    ndarray of shape (H, W), float32
        Disparity in pixels, NaN where unknown (non-finite in a PFM stays non-finite).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the file is not a one-channel disparity map or `scale` is not positive.
    """
    p = Path(path)
    s = 1.0 if scale is None else float(scale)
    if not np.isfinite(s) or s <= 0:
        raise ValueError(f"scale must be finite and > 0; got {scale!r}")
    if p.suffix.lower() == ".pfm":
        arr = read_pfm(p)
        if arr.ndim != 2:
            raise ValueError(f"{str(p)!r} has 3 channels; a disparity PFM has one")
        return arr / np.float32(s) if s != 1.0 else arr
    import cv2

    if not p.is_file():
        raise FileNotFoundError(f"no such disparity file: {str(p)!r}")
    raw = cv2.imdecode(np.fromfile(p, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise ValueError(f"{str(p)!r} is not a readable disparity image")
    if raw.ndim != 2:
        raise ValueError(f"{str(p)!r} has {raw.shape[2]} channels; a disparity map has one")
    out = raw.astype(np.float32) / np.float32(s)
    if np.issubdtype(raw.dtype, np.integer):
        out[raw == 0] = np.nan
    return out
