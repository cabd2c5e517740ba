"""Shared input checkers, called once at each public entry point.

Each checker returns the validated (and, for images, converted) array, or raises
``ValueError`` / ``TypeError`` with a message naming the argument, the expected
and the received value.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

__all__ = [
    "check_choice",
    "check_flow",
    "check_image",
    "check_image_pair",
    "check_int",
    "check_points",
    "check_positive",
]


def check_image(
    image: object, name: str = "image", *, gray: bool = False, min_size: int = 2
) -> np.ndarray:
    """Validate an image and convert it to float32 in [0, 1].

    Parameters
    ----------
    image : array_like of shape (H, W) or (H, W, 3)
        uint8 (scaled by 1/255), uint16 (scaled by 1/65535), bool or float image.
    name : str
        Argument name used in error messages.
    gray : bool, default False
        Convert RGB to gray (ITU-R BT.601 luma weights) and return (H, W).
    min_size : int, default 2
        Smallest accepted height and width.

    Returns
    -------
    ndarray of shape (H, W) or (H, W, 3), float32
        A new array; the input is never modified.

    Raises
    ------
    TypeError
        If `image` is not a numeric array.
    ValueError
        If the shape is wrong, the image is smaller than `min_size`, or it holds
        NaN or infinite values.
    """
    arr = np.asarray(image)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        raise TypeError(f"{name} must be a numeric array; got dtype {arr.dtype}")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3):
        raise ValueError(f"{name} must have shape (H, W) or (H, W, 3); got {arr.shape}")
    if arr.shape[0] < min_size or arr.shape[1] < min_size:
        raise ValueError(
            f"{name} must be at least {min_size}x{min_size} pixels; got "
            f"{arr.shape[0]}x{arr.shape[1]}"
        )
    if arr.dtype == np.uint8:
        out = arr.astype(np.float32) / np.float32(255.0)
    elif arr.dtype == np.uint16:
        out = arr.astype(np.float32) / np.float32(65535.0)
    else:
        out = arr.astype(np.float32, copy=True)
        if not np.isfinite(out).all():
            raise ValueError(f"{name} contains NaN or infinite pixel values")
    if gray and out.ndim == 3:
        out = out @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    return out


def check_image_pair(
    image0: object, image1: object, *, gray: bool = True, min_size: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """Validate two frames of the same size (see `check_image`).

    Returns
    -------
    (ndarray, ndarray)
        Both frames as float32, gray (H, W) when `gray` is True.
    """
    a = check_image(image0, "image0", gray=gray, min_size=min_size)
    b = check_image(image1, "image1", gray=gray, min_size=min_size)
    if a.shape[:2] != b.shape[:2]:
        raise ValueError(f"image1 must have the size of image0 {a.shape[:2]}; got {b.shape[:2]}")
    if a.shape != b.shape:
        raise ValueError(f"image1 must have the shape of image0 {a.shape}; got {b.shape}")
    return a, b


def check_flow(
    flow: object, name: str = "flow", *, shape: tuple[int, int] | None = None
) -> np.ndarray:
    """Validate a flow field (H, W, 2); NaN marks unknown flow.

    Parameters
    ----------
    flow : array_like of shape (H, W, 2)
        ``[..., 0] = u`` (columns), ``[..., 1] = v`` (rows).
    name : str
        Argument name used in error messages.
    shape : (int, int), optional
        Required (H, W).

    Returns
    -------
    ndarray of shape (H, W, 2), float32
    """
    arr = np.asarray(flow)
    if not np.issubdtype(arr.dtype, np.number):
        raise TypeError(f"{name} must be a numeric array; got dtype {arr.dtype}")
    if arr.ndim != 3 or arr.shape[2] != 2:
        raise ValueError(f"{name} must have shape (H, W, 2); got {arr.shape}")
    if shape is not None and arr.shape[:2] != tuple(shape):
        raise ValueError(f"{name} must have size {tuple(shape)}; got {arr.shape[:2]}")
    if np.isinf(arr).any():
        raise ValueError(f"{name} contains infinite values (use NaN for unknown flow)")
    return arr.astype(np.float32, copy=False)


def check_points(points: object, name: str = "points", *, dim: int = 2) -> np.ndarray:
    """Validate an (N, dim) array of finite point coordinates (float64)."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ValueError(f"{name} must have shape (N, {dim}); got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or infinite coordinates")
    return arr


def check_positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    """Validate a positive (or non-negative) finite scalar."""
    try:
        val = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number; got {value!r}") from None
    if not np.isfinite(val) or val < 0 or (val == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}; got {value!r}")
    return val


def check_choice(value: object, choices: Iterable[str], name: str) -> str:
    """Validate that `value` is one of `choices` (one message for every option).

    Raises
    ------
    ValueError
        ``"unknown NAME 'x' (did you mean 'y'?); choose one of: a, b"``.
    """
    from motion4d._registry import unknown_choice_message

    options = list(choices)
    if not isinstance(value, str) or value not in options:
        raise ValueError(unknown_choice_message(name, value, options))
    return value


def check_int(
    value: object, name: str, *, minimum: int | None = None, maximum: int | None = None
) -> int:
    """Validate an integer (bools and non-integral floats refused) inside optional bounds.

    Raises
    ------
    TypeError
        If `value` is not an integer.
    ValueError
        If it lies outside ``[minimum, maximum]``.
    """
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if not (isinstance(value, float | np.floating) and float(value).is_integer()):
            raise TypeError(f"{name} must be an integer; got {value!r}")
    val = int(value)  # type: ignore[arg-type]
    if minimum is not None and val < minimum:
        raise ValueError(f"{name} must be >= {minimum}; got {val}")
    if maximum is not None and val > maximum:
        raise ValueError(f"{name} must be <= {maximum}; got {val}")
    return val
