"""Training data of the 4D models: posed images with times, background, optional points.

`SceneData` is what every `motion4d.fourd.model.Model4D` fits: images composited on the
dataset's background colour, one camera and one time per image, and what the scene
offers for initialisation (a point cloud, depth maps). `load_scene` reads a scene folder
in any supported layout (`motion4d.io.scene`: D-NeRF / nerfstudio ``transforms*.json``;
`motion4d.io.panoptic`: Dynamic 3D Gaussians / CMU Panoptic ``*_meta.json``),
optionally downscaled so the longer image side is at most `max_size` pixels (the
intrinsics scaled with it).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from motion4d.types import Camera

__all__ = ["SceneData", "load_cameras", "load_scene", "scale_camera"]


def scale_camera(camera: Camera, width: int, height: int) -> Camera:
    """`camera` resampled to ``width x height`` (focal lengths and principal point scaled)."""
    sx, sy = width / camera.width, height / camera.height
    K = np.diag([sx, sy, 1.0]) @ camera.K
    return replace(camera, K=K, width=int(width), height=int(height))


@dataclass(frozen=True)
class SceneData:
    """Posed training images of a (dynamic) scene.

    Attributes
    ----------
    images : ndarray of shape (F, H, W, 3), float32
        In [0, 1], already composited on `background` where the files had alpha.
    cameras : tuple of Camera
        One per image (world-to-camera, OpenCV axes), of size W x H.
    times : ndarray of shape (F,)
        Normalised times in [0, 1].
    background : tuple of float
        The dataset's background colour (white for D-NeRF, black otherwise).
    views : ndarray of shape (F,), int
        Camera index of each image (-1 when unknown).
    points, colors : ndarray of shape (P, 3) or None
        A point cloud shipped with the scene (SfM points, a PLY), RGB in [0, 1].
    depths : ndarray of shape (F, H, W) or None
        Camera-frame depth per pixel, when the scene has it.
    name : str
        Where the data came from.
    """

    images: np.ndarray
    cameras: tuple[Camera, ...]
    times: np.ndarray
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    views: np.ndarray | None = None
    points: np.ndarray | None = None
    colors: np.ndarray | None = None
    depths: np.ndarray | None = None
    name: str = ""
    meta: dict = field(default_factory=dict)

    @classmethod
    def from_views(cls, views: Sequence[Any], *, name: str = "") -> SceneData:
        """Stack rendered views (``motion4d.synth.RenderedView``-like) into a scene.

        Parameters
        ----------
        views : sequence
            Objects with ``image``, ``camera``, ``time`` and ``view`` attributes, and a
            ``depth`` map (or None) each, such as a synthetic scene's ``train`` split.
        name : str, default ""

        Returns
        -------
        SceneData
            With depth maps when every view has one.
        """
        depths = [getattr(v, "depth", None) for v in views]
        return cls(
            np.stack([v.image for v in views]),
            tuple(v.camera for v in views),
            np.array([v.time for v in views]),
            views=np.array([v.view for v in views]),
            depths=None if any(d is None for d in depths) else np.stack(depths),
            name=name,
        )

    def __post_init__(self) -> None:
        imgs = np.asarray(self.images, dtype=np.float32)
        if imgs.ndim != 4 or imgs.shape[3] != 3 or len(imgs) == 0:
            raise ValueError(f"images must have shape (F, H, W, 3), F >= 1; got {imgs.shape}")
        if not np.isfinite(imgs).all():
            raise ValueError("images contain NaN or infinite values")
        object.__setattr__(self, "images", imgs)
        cams = tuple(self.cameras)
        if len(cams) != len(imgs):
            raise ValueError(f"need one camera per image ({len(imgs)}); got {len(cams)}")
        for i, c in enumerate(cams):
            if (c.height, c.width) != imgs.shape[1:3]:
                raise ValueError(
                    f"camera {i} is {c.width}x{c.height}; images are "
                    f"{imgs.shape[2]}x{imgs.shape[1]}"
                )
        object.__setattr__(self, "cameras", cams)
        t = np.asarray(self.times, dtype=np.float64).reshape(-1)
        if t.shape != (len(imgs),):
            raise ValueError(f"times must have shape ({len(imgs)},); got {t.shape}")
        if not np.isfinite(t).all() or (t < 0).any() or (t > 1).any():
            raise ValueError("times must be finite and in [0, 1]")
        object.__setattr__(self, "times", t)
        bg = tuple(float(v) for v in self.background)
        if len(bg) != 3 or not all(math.isfinite(v) and 0 <= v <= 1 for v in bg):
            raise ValueError(f"background must be 3 values in [0, 1]; got {self.background!r}")
        object.__setattr__(self, "background", bg)
        views = (
            np.full(len(imgs), -1, dtype=np.int64)
            if self.views is None
            else np.asarray(self.views, dtype=np.int64).reshape(-1)
        )
        if views.shape != (len(imgs),):
            raise ValueError(f"views must have shape ({len(imgs)},); got {views.shape}")
        object.__setattr__(self, "views", views)
        if self.points is not None:
            pts = np.asarray(self.points, dtype=np.float64)
            if pts.ndim != 2 or pts.shape[1] != 3 or not np.isfinite(pts).all():
                raise ValueError(f"points must be a finite (P, 3) array; got {pts.shape}")
            col = None if self.colors is None else np.asarray(self.colors, dtype=np.float64)
            if col is not None and col.shape != pts.shape:
                raise ValueError(f"colors must have shape {pts.shape}; got {col.shape}")
            object.__setattr__(self, "points", pts)
            object.__setattr__(self, "colors", col)
        if self.depths is not None:
            d = np.asarray(self.depths, dtype=np.float32)
            if d.shape != imgs.shape[:3]:
                raise ValueError(f"depths must have shape {imgs.shape[:3]}; got {d.shape}")
            object.__setattr__(self, "depths", d)

    @property
    def width(self) -> int:
        """Image width in pixels."""
        return int(self.images.shape[2])

    @property
    def height(self) -> int:
        """Image height in pixels."""
        return int(self.images.shape[1])

    @property
    def unique_times(self) -> np.ndarray:
        """The distinct training times, sorted."""
        return np.unique(self.times)

    def fit_meta(self, iters: int, *, times=None, background=None) -> dict:
        """The metadata every fitted model records of its scene and fit.

        Parameters
        ----------
        iters : int
            Optimisation steps of the fit.
        times : array_like, optional
            The model's times (default `unique_times`).
        background : sequence of float, optional
            The background colour rendered behind the model (default the scene's).

        Returns
        -------
        dict
            ``background``, ``width``, ``height``, ``times``, ``scene`` and ``iters``;
            each model adds its own keys after these.
        """
        return {
            "background": list(self.background if background is None else background),
            "width": self.width,
            "height": self.height,
            "times": [float(t) for t in (self.unique_times if times is None else times)],
            "scene": self.name,
            "iters": int(iters),
        }

    def at_time(self, t: float) -> SceneData:
        """The images taken at time `t` (a static scene of one time)."""
        sel = np.isclose(self.times, t)
        if not sel.any():
            raise ValueError(f"no image at time {t}")
        return self.select(sel)

    def select(self, keep: object) -> SceneData:
        """The images where the boolean mask `keep` (one entry per image) is true.

        Images, cameras, times, views and depths are subset alike; the shipped
        points and everything else are kept as they are.

        Raises
        ------
        ValueError
            If `keep` is not a boolean array with one entry per image.
        """
        sel = np.asarray(keep)
        if sel.dtype != np.bool_ or sel.shape != (len(self.images),):
            raise ValueError(
                f"keep must be a bool array of shape ({len(self.images)},); got {sel.dtype} "
                f"{sel.shape}"
            )
        return replace(
            self,
            images=self.images[sel],
            cameras=tuple(c for c, s in zip(self.cameras, sel, strict=True) if s),
            times=self.times[sel],
            views=self.views[sel],
            depths=None if self.depths is None else self.depths[sel],
        )


def load_scene(
    folder: str | os.PathLike[str],
    split: str = "train",
    *,
    max_size: int | None = None,
    size: tuple[int, int] | None = None,
    background: tuple[float, float, float] | None = None,
    with_images: bool = True,
) -> SceneData:
    """Read a scene folder in any supported layout.

    Parameters
    ----------
    folder : path-like
        Holds ``transforms_<split>.json`` (or ``transforms.json``), or
        ``<split>_meta.json`` with ``ims/`` (CMU Panoptic / Dynamic 3D Gaussians).
    split : str, default "train"
    max_size : int, optional
        Downscale (area averaging) so the longer side is at most this many pixels.
    size : (int, int), optional
        ``(width, height)`` of the images when the transforms file does not say and
        the images are absent (rendering targets).
    background : tuple of float, optional
        Colour to composite RGBA images on; the layout's default otherwise (white for
        the D-NeRF layout, as D-NeRF evaluates; black for Panoptic).
    with_images : bool, default True
        Read the images (False: cameras and times only, images left at the background).

    Returns
    -------
    SceneData

    Raises
    ------
    FileNotFoundError, ValueError
        Missing or malformed scene (one-line messages).
    """
    from pathlib import Path

    from motion4d.io.image import fit_size
    from motion4d.io.scene import (
        find_transforms,
        load_split_images,
        read_scene_points,
        read_transforms,
    )

    if max_size is not None and (int(max_size) != max_size or max_size < 8):
        raise ValueError(f"max_size must be an integer >= 8; got {max_size!r}")
    root = Path(folder)
    if not root.is_dir():
        raise FileNotFoundError(f"scene folder does not exist: {str(root)!r}")
    if (root / f"{split}_meta.json").is_file():
        from motion4d.io.panoptic import read_panoptic, read_panoptic_points

        sp = read_panoptic(root / f"{split}_meta.json", check_images=with_images)
        default_bg = (0.0, 0.0, 0.0)
        pc = read_panoptic_points(root)
    else:
        sp = read_transforms(find_transforms(root, split), check_images=with_images, size=size)
        default_bg = (1.0, 1.0, 1.0)
        pc = read_scene_points(sp)
    bg = default_bg if background is None else tuple(float(v) for v in background)
    h, w = fit_size(sp.height, sp.width, max_size)
    if with_images:
        images = load_split_images(sp, background=bg, size=(h, w))
    else:
        images = np.broadcast_to(np.asarray(bg, np.float32), (len(sp.frames), h, w, 3))
    cams = tuple(scale_camera(f.camera, w, h) for f in sp.frames)
    depths = None
    if with_images and all(f.depth_path is not None and f.depth_path.is_file() for f in sp.frames):
        import cv2

        ds = []
        for f in sp.frames:
            d = np.load(f.depth_path)
            if d.shape != (sp.height, sp.width):
                raise ValueError(f"depth map {str(f.depth_path)!r} does not match its image size")
            if (h, w) != d.shape:
                d = cv2.resize(d.astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST)
            ds.append(d)
        depths = np.stack(ds)
    views = np.array([-1 if f.view is None else f.view for f in sp.frames])
    return SceneData(
        images=images,
        cameras=cams,
        times=sp.times,
        background=bg,
        views=views,
        points=None if pc is None else pc[0],
        colors=None if pc is None else pc[1],
        depths=depths,
        name=str(sp.path),
        meta={"source_width": sp.width, "source_height": sp.height},
    )


def load_cameras(
    path: str | os.PathLike[str],
    *,
    max_size: int | None = None,
    size: tuple[int, int] | None = None,
):
    """The frames and cameras of one ``transforms*.json`` or ``*_meta.json`` file.

    Images need not exist (rendering targets); the image size comes from the file, the
    first image, the training split beside it, or `size` (``(width, height)``).

    Returns
    -------
    split : motion4d.io.scene.SceneSplit
    cameras : list of Camera
        Scaled so the longer side is at most `max_size`.
    """
    from pathlib import Path

    from motion4d.io.image import fit_size
    from motion4d.io.scene import read_transforms

    p = Path(path)
    if p.name.endswith("_meta.json"):
        from motion4d.io.panoptic import read_panoptic

        sp = read_panoptic(p, check_images=False)
    else:
        sp = read_transforms(p, check_images=False, size=size)
    h, w = fit_size(sp.height, sp.width, max_size)
    return sp, [scale_camera(f.camera, w, h) for f in sp.frames]
