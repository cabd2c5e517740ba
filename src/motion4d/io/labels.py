"""Label maps as 8-bit PNG files: the file format of ``motion4d segment``'s output.

One gray PNG per frame; pixel value k is layer k (0 = background, 1..K-1 = objects) and
`UNLABELLED_CODE` (255) marks unlabelled pixels (label -1 in memory). At most 255
layers fit.
"""

from __future__ import annotations

import os

import numpy as np

from motion4d.io.image import decode_image_file, write_image

__all__ = [
    "MAX_LABEL_LAYERS",
    "UNLABELLED_CODE",
    "decode_label_map",
    "encode_label_map",
    "read_label_map",
    "write_label_map",
]

UNLABELLED_CODE = 255
"""PNG value of an unlabelled pixel (label -1)."""

MAX_LABEL_LAYERS = UNLABELLED_CODE
"""Most layers an 8-bit label map holds (labels 0..254)."""


def encode_label_map(labels: np.ndarray) -> np.ndarray:
    """Labels (-1 = unlabelled) as 8-bit codes (255 = unlabelled).

    Parameters
    ----------
    labels : ndarray of int, any shape
        Layer ids in ``[-1, 254]``.

    Returns
    -------
    ndarray of uint8, the shape of `labels`

    Raises
    ------
    ValueError
        If a label is below -1 or above 254 (more layers than 8-bit maps hold).
    """
    lab = np.asarray(labels)
    if lab.size and (int(lab.max()) >= UNLABELLED_CODE or int(lab.min()) < -1):
        raise ValueError(
            f"labels must lie in [-1, {UNLABELLED_CODE - 1}] for 8-bit label maps; "
            f"got {int(lab.min())}..{int(lab.max())} ({int(lab.max()) + 1} layers)"
        )
    return np.where(lab >= 0, lab, UNLABELLED_CODE).astype(np.uint8)


def decode_label_map(codes: np.ndarray) -> np.ndarray:
    """8-bit codes back to labels: 255 -> -1, others unchanged (int32)."""
    c = np.asarray(codes)
    if c.dtype != np.uint8:
        raise ValueError(f"label map codes must be uint8; got {c.dtype}")
    return np.where(c == UNLABELLED_CODE, -1, c.astype(np.int32)).astype(np.int32)


def write_label_map(path: str | os.PathLike[str], labels: np.ndarray) -> None:
    """Write one (H, W) label map as an 8-bit gray PNG, atomically (`encode_label_map`)."""
    lab = np.asarray(labels)
    if lab.ndim != 2:
        raise ValueError(f"labels must have shape (H, W); got {lab.shape}")
    write_image(path, encode_label_map(lab))


def read_label_map(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a label map written by `write_label_map` -> (H, W) int32 labels (-1 unlabelled).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If it is not an 8-bit single-channel image.
    """
    from pathlib import Path

    p = Path(path)
    raw = decode_image_file(p, "label map")
    if raw.ndim != 2 or raw.dtype != np.uint8:
        raise ValueError(
            f"{str(p)!r} is not an 8-bit gray label map (shape {raw.shape}, {raw.dtype})"
        )
    return decode_label_map(raw)
