"""Shared pieces of motion4d.sfm: the optional pycolmap import and the result type."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

import numpy as np

from motion4d.types import Camera

__all__ = [
    "CAMERA_MODELS",
    "SfMResult",
    "check_image_sizes",
    "list_images",
    "require_pycolmap",
]

#: COLMAP camera models the pipeline accepts (pinhole part + radial distortion).
CAMERA_MODELS = ("SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV")


def require_pycolmap() -> ModuleType:
    """Import pycolmap or raise an ImportError that says how to install it."""
    try:
        import pycolmap
    except ImportError as err:  # pragma: no cover - exercised without the extra
        raise ImportError("motion4d.sfm requires pycolmap: pip install 'motion4d[sfm]'") from err
    return pycolmap


@dataclass(frozen=True)
class SfMResult:
    """Cameras and sparse points of a reconstruction; falsy when nothing registered.

    Attributes
    ----------
    cameras : dict of str to Camera
        Registered images by file name: world-to-camera pinhole cameras, OpenCV axes
        (the distortion of the fitted camera model is dropped).
    points : ndarray of shape (P, 3), float64
    colors : ndarray of shape (P, 3), uint8
    image_names : tuple of str
        Every input image, registered or not, in input order.
    reprojection_rmse : float
        RMS reprojection error (pixels) over all observations of `points`.
    engine : str
        ``"colmap-incremental"``, ``"colmap-global"`` or ``"factorization"``.
    message : str
        Why the result is falsy, or notes.
    model : object
        The engine's own model (a ``pycolmap.Reconstruction``), or None.
    stats : dict
        Engine-specific numbers (matched pairs, seconds, ...).
    """

    cameras: dict[str, Camera]
    points: np.ndarray
    colors: np.ndarray
    image_names: tuple[str, ...]
    reprojection_rmse: float
    engine: str
    message: str = ""
    model: object = None
    stats: dict[str, float] = field(default_factory=dict)

    def __bool__(self) -> bool:
        return self.num_registered >= 2 and not self.message

    @property
    def num_registered(self) -> int:
        """Number of registered images (keyframes factored, for the factorization)."""
        if self.engine == "factorization":
            return int(self.stats.get("num_frames", 0))
        return len(self.cameras)


def list_images(root: Path) -> list[str]:
    """Names of the image files of a folder (`motion4d.io.image.image_files`), sorted."""
    from motion4d.io.image import image_files

    if not root.is_dir():
        raise FileNotFoundError(f"no such image folder: {str(root)!r}")
    return [p.name for p in image_files(root)]


def check_image_sizes(root: Path, names: Sequence[str]) -> None:
    """All images must exist, decode and share one size (one camera)."""
    from motion4d.io.image import decode_image_file

    size0 = None
    for name in names:
        img = decode_image_file(root / name)
        size = (img.shape[1], img.shape[0])
        if size0 is None:
            size0 = size
        elif size != size0:
            raise ValueError(
                f"images of one camera must share one size: {name} is {size[0]}x{size[1]}, "
                f"{names[0]} is {size0[0]}x{size0[1]}"
            )
