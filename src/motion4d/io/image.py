"""Image read/write through OpenCV, RGB in and out."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from motion4d._validate import check_image
from motion4d.io.atomic import atomic_path

__all__ = [
    "IMAGE_EXTENSIONS",
    "fit_size",
    "image_size",
    "read_image",
    "resize_images",
    "write_image",
]

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")


def image_files(folder: str | os.PathLike[str]) -> list[Path]:
    """The image files of a folder (suffix in `IMAGE_EXTENSIONS`, any case), sorted by name.

    The one listing of an image folder: the frames of `motion4d.io.VideoReader` and the
    images `motion4d.sfm` hands to COLMAP.
    """
    return sorted(
        p for p in Path(folder).iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS and p.is_file()
    )


def read_image(path: str | os.PathLike[str], *, gray: bool = False) -> np.ndarray:
    """Read an image file as float32 in [0, 1].

    Parameters
    ----------
    path : path-like
        PNG, JPEG, BMP, TIFF, PPM/PGM or WebP file.
    gray : bool, default False
        Return (H, W) luma instead of (H, W, 3) RGB.

    Returns
    -------
    ndarray of shape (H, W) or (H, W, 3), float32

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the file is empty, truncated or not an image.
    """
    p = Path(path)
    raw = decode_image_file(p)
    if raw.ndim == 3:
        if raw.shape[2] == 4:
            raw = raw[..., :3]
        raw = raw[..., ::-1]
    return check_image(raw, str(p), gray=gray, min_size=1)


def decode_image_file(path: str | os.PathLike[str], what: str = "image file") -> np.ndarray:
    """The pixels of an image file as OpenCV decodes them (BGR order, any depth).

    Parameters
    ----------
    path : path-like
    what : str, default "image file"
        What the file is, for the missing-file message.

    Returns
    -------
    ndarray of shape (H, W) or (H, W, C)

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the file is empty or OpenCV cannot decode it.
    """
    import cv2

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no such {what}: {str(p)!r}")
    data = np.fromfile(p, dtype=np.uint8)
    if data.size == 0:
        raise ValueError(f"{str(p)!r} is empty")
    raw = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise ValueError(f"{str(p)!r} is not a readable image (corrupt or unsupported format)")
    return raw


def write_image(path: str | os.PathLike[str], image: np.ndarray) -> None:
    """Write an image atomically; float input is clipped to [0, 1] and saved as 8 bit.

    Parameters
    ----------
    path : path-like
        Output file; the extension picks the format.
    image : ndarray of shape (H, W) or (H, W, 3)
        uint8, uint16 (kept 16 bit for PNG/TIFF) or float in [0, 1], RGB order.
    """
    import cv2

    arr = np.asarray(image)
    if arr.dtype not in (np.uint8, np.uint16):
        arr = (np.clip(check_image(arr, "image", min_size=1), 0.0, 1.0) * 255.0 + 0.5).astype(
            np.uint8
        )
    elif arr.ndim not in (2, 3):
        raise ValueError(f"image must have shape (H, W) or (H, W, 3); got {arr.shape}")
    if arr.ndim == 3:
        arr = np.ascontiguousarray(arr[..., ::-1])
    suffix = Path(path).suffix.lower()
    if suffix not in IMAGE_EXTENSIONS:
        raise ValueError(f"unknown image extension {suffix!r} in {str(path)!r}")
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), arr):
            raise OSError(f"could not write image {str(path)!r}")


def image_size(path: str | os.PathLike[str]) -> tuple[int, int]:
    """``(width, height)`` of an image file, read from the decoded image.

    Raises
    ------
    FileNotFoundError
        If the file is missing or empty.
    ValueError
        If it is not a readable image.
    """
    import cv2

    p = Path(path)
    data = np.fromfile(p, dtype=np.uint8) if p.is_file() else None
    if data is None or data.size == 0:
        raise FileNotFoundError(f"image file not found: {str(p)!r}")
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{str(p)!r} is not a readable image")
    return int(img.shape[1]), int(img.shape[0])


def fit_size(height: int, width: int, max_side: int | None) -> tuple[int, int]:
    """Size (height, width) scaled down so the longer side is at most `max_side`.

    Sizes already within the limit (or ``max_side=None``) are returned
    unchanged; a scaled side is never below 8 pixels.

    Parameters
    ----------
    height, width : int
    max_side : int or None

    Returns
    -------
    (int, int)
    """
    if max_side is None or max(height, width) <= max_side:
        return int(height), int(width)
    s = max_side / max(height, width)
    return max(8, round(height * s)), max(8, round(width * s))


def resize_images(
    images: np.ndarray, size: tuple[int, int], *, nearest: bool = False
) -> np.ndarray:
    """Resize a stack of images (or label maps) to ``size = (height, width)``.

    Area averaging (`cv2.INTER_AREA`, alias-free when shrinking) by default;
    nearest-neighbour for label maps. The input comes back as is when it has
    the size already.

    Parameters
    ----------
    images : ndarray of shape (N, H, W) or (N, H, W, C)
    size : (int, int)
    nearest : bool, default False

    Returns
    -------
    ndarray of shape (N, height, width[, C]), the input's dtype
        float16 images (which OpenCV does not resize) are resized one at a time in
        float32 and come back float32.
    """
    import cv2

    arr = np.asarray(images)
    if arr.ndim not in (3, 4):
        raise ValueError(f"images must have shape (N, H, W) or (N, H, W, C); got {arr.shape}")
    if arr.shape[1:3] == tuple(size):
        return arr
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_AREA
    dsize = (int(size[1]), int(size[0]))
    cast = np.float32 if arr.dtype == np.float16 else arr.dtype
    return np.stack(
        [cv2.resize(a.astype(cast, copy=False), dsize, interpolation=interp) for a in arr]
    )
