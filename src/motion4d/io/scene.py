"""Multi-view (dynamic) scenes in the D-NeRF / nerfstudio ``transforms.json`` layout.

A scene folder holds ``transforms_train.json`` and ``transforms_test.json`` (and
optionally ``transforms_val.json``, or a single nerfstudio ``transforms.json``).
Each file has intrinsics at the top level (``camera_angle_x`` as in D-NeRF, or
``fl_x, fl_y, cx, cy, w, h`` as in nerfstudio; a frame may override them) and a
list of ``frames`` with ``file_path``, ``transform_matrix`` (camera-to-world, OpenGL
camera axes: x right, y up, z backward) and, for dynamic scenes, ``time`` in
[0, 1]. Extra keys written by `motion4d.synth.dynamic_scene` (``depth_file_path``,
``flow_file_path``, ``view``) are read when present.

Cameras come back as `motion4d.types.Camera` (world-to-camera, OpenCV axes).

References
----------
.. [1] A. Pumarola, E. Corona, G. Pons-Moll, F. Moreno-Noguer, "D-NeRF: Neural
   Radiance Fields for Dynamic Scenes", CVPR 2021 (the dynamic layout with ``time``).
.. [2] M. Tancik et al., "Nerfstudio: A Modular Framework for Neural Radiance Field
   Development", SIGGRAPH 2023 (the ``fl_x, fl_y, cx, cy, w, h`` intrinsics).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from motion4d.io.atomic import atomic_path
from motion4d.io.image import image_size
from motion4d.types import Camera

__all__ = [
    "SceneFrame",
    "SceneSplit",
    "find_transforms",
    "load_split_images",
    "read_rgba",
    "read_scene_points",
    "read_transforms",
    "safe_path",
    "scene_folders",
    "write_transforms",
]

_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".exr", ".webp")


@dataclass(frozen=True)
class SceneFrame:
    """One image of a scene: where it is, which camera took it, and when.

    Attributes
    ----------
    file_path : str
        The ``file_path`` entry as written in the JSON file.
    image_path : Path
        Resolved image file (``.png`` appended when `file_path` has no suffix).
    camera : Camera
        World-to-camera pinhole camera, OpenCV axes.
    time : float
        Normalised time in [0, 1] (0 for static scenes).
    view : int or None
        Camera index, when the file says it.
    depth_path, flow_path : Path or None
        Ground-truth depth (``.npy``) and flow to the next frame of the same view
        (``.flo``), when present.
    """

    file_path: str
    image_path: Path
    camera: Camera
    time: float
    view: int | None = None
    depth_path: Path | None = None
    flow_path: Path | None = None


@dataclass(frozen=True)
class SceneSplit:
    """The frames of one ``transforms_*.json`` file.

    Attributes
    ----------
    path : Path
        The JSON file.
    frames : tuple of SceneFrame
    width, height : int
        Common image size.
    meta : dict
        The other top-level keys of the file.
    """

    path: Path
    frames: tuple[SceneFrame, ...]
    width: int
    height: int
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def times(self) -> np.ndarray:
        """Times of the frames, shape (F,)."""
        return np.array([f.time for f in self.frames], dtype=np.float64)


def find_transforms(folder: str | os.PathLike[str], split: str = "train") -> Path:
    """Locate ``transforms_<split>.json`` in `folder` (or nerfstudio's ``transforms.json``).

    Raises
    ------
    FileNotFoundError
        If neither exists.
    """
    root = Path(folder)
    if not root.is_dir():
        raise FileNotFoundError(f"scene folder does not exist: {str(root)!r}")
    for name in (f"transforms_{split}.json", "transforms.json"):
        if (root / name).is_file():
            return root / name
    raise FileNotFoundError(f"no transforms_{split}.json or transforms.json in {str(root)!r}")


def scene_folders(root: str | os.PathLike[str], names: str | None = None) -> list[Path]:
    """The scene folders (those holding ``transforms_train.json``) directly under `root`.

    Parameters
    ----------
    root : path-like
        A folder of scenes, e.g. ``../shared/data/fourd/mujoco``.
    names : str, optional
        Comma-separated folder names to keep; all scenes when None or empty.

    Returns
    -------
    list of Path
        The scene folders, sorted by name.

    Raises
    ------
    FileNotFoundError
        If `root` is not a folder, or no scene (of `names`) is under it.
    """
    base = Path(root)
    if not base.is_dir():
        raise FileNotFoundError(f"no scene folder {str(base)!r}")
    found = sorted(p for p in base.iterdir() if (p / "transforms_train.json").is_file())
    if names:
        keep = set(names.split(","))
        found = [p for p in found if p.name in keep]
    if not found:
        raise FileNotFoundError(f"no scenes{' ' + names if names else ''} under {str(base)!r}")
    return found


def _number(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{what} must be a number; got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{what} must be finite; got {value!r}")
    return v


def read_json_object(path: Path, what: str) -> dict[str, Any]:
    """The JSON object of a UTF-8 file, the one reading of the scene formats' JSON files.

    Raises FileNotFoundError (``no such <what>``) if the file is missing, ValueError if
    it is not valid JSON or holds something other than an object.
    """
    if not path.is_file():
        raise FileNotFoundError(f"no such {what}: {str(path)!r}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{str(path)!r} is not valid JSON: {err}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{str(path)!r} must hold a JSON object; got {type(data).__name__}")
    return data


def safe_path(root: Path, rel: str, where: str) -> Path:
    """`rel` resolved under the scene folder `root`; ValueError if it would escape it."""
    q = Path(rel)
    if q.is_absolute() or ".." in q.parts:
        raise ValueError(
            f"{where}: path {rel!r} must be relative to the scene folder, without '..'"
        )
    p = root / q
    try:
        p.resolve().relative_to(root.resolve())
    except ValueError:
        raise ValueError(f"{where}: path {rel!r} leaves the scene folder") from None
    return p


def _resolve_image(root: Path, file_path: str, where: str = "scene") -> Path:
    p = safe_path(root, file_path, where)
    if p.suffix.lower() in _IMAGE_SUFFIXES:
        return p
    return p.with_name(p.name + ".png")


def _intrinsics(src: dict[str, Any], base: dict[str, Any], where: str) -> dict[str, float]:
    out = dict(base)
    for key in ("fl_x", "fl_y", "cx", "cy", "w", "h", "camera_angle_x", "camera_angle_y"):
        if key in src:
            out[key] = _number(src[key], f"{where} {key}")
    return out


def _camera(intr: dict[str, float], c2w: np.ndarray, size: tuple[int, int], where: str) -> Camera:
    w, h = size
    if "fl_x" in intr:
        fx = intr["fl_x"]
        fy = intr.get("fl_y", fx)
    elif "camera_angle_x" in intr:
        ax = intr["camera_angle_x"]
        if not 0.0 < ax < math.pi:
            raise ValueError(f"{where} camera_angle_x must be in (0, pi); got {ax}")
        fx = 0.5 * w / math.tan(0.5 * ax)
        ay = intr.get("camera_angle_y")
        fy = 0.5 * h / math.tan(0.5 * ay) if ay else fx
    else:
        raise ValueError(f"{where} has no intrinsics: needs 'camera_angle_x' or 'fl_x'")
    if fx <= 0 or fy <= 0:
        raise ValueError(f"{where} focal lengths must be > 0; got {fx}, {fy}")
    K = np.array(
        [[fx, 0.0, intr.get("cx", w / 2.0)], [0.0, fy, intr.get("cy", h / 2.0)], [0, 0, 1]]
    )
    rot = c2w[:3, :3]
    det = np.linalg.det(rot)
    if not np.isfinite(det) or abs(det) < 1e-6:
        raise ValueError(f"{where} transform_matrix is not invertible (det {det:.3g})")
    if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-3) or det < 0:
        raise ValueError(
            f"{where} transform_matrix is not a rigid transform (rotation + translation)"
        )
    u, _, vt = np.linalg.svd(rot)
    c2w = c2w.copy()
    c2w[:3, :3] = u @ vt
    from motion4d.geometry.camera import camera_from_c2w

    return camera_from_c2w(c2w, K, w, h, convention="opengl")


def _fallback_size(p: Path, size: tuple[int, int] | None) -> tuple[int, int] | None:
    """Image size for a file without ``w``/``h`` whose images are absent."""
    if size is not None:
        w, h = (int(v) for v in size)
        return w, h
    train = p.parent / "transforms_train.json"
    if train.is_file() and train != p:
        try:
            sp = read_transforms(train, check_images=False)
        except (ValueError, FileNotFoundError):
            return None
        return sp.width, sp.height
    return None


def read_transforms(
    path: str | os.PathLike[str],
    *,
    check_images: bool = True,
    size: tuple[int, int] | None = None,
) -> SceneSplit:
    """Read and validate one ``transforms*.json`` file ([1]_, [2]_).

    Parameters
    ----------
    path : path-like
        The JSON file; image paths are resolved relative to its folder.
    check_images : bool, default True
        Require every image file to exist (sizes are checked by `load_split_images`).
    size : (int, int), optional
        ``(width, height)`` when the file has no ``w`` / ``h`` (real D-NeRF files carry
        only ``camera_angle_x``): otherwise the size of the first image that exists,
        else that of ``transforms_train.json`` beside the file, as D-NeRF and
        nerfstudio loaders do.

    Returns
    -------
    SceneSplit

    Raises
    ------
    FileNotFoundError
        If the file (or, with `check_images`, an image) is missing.
    ValueError
        If the JSON is malformed, a key is missing, a matrix is not an invertible
        rigid transform, a time is outside [0, 1], the intrinsics are invalid or a
        path leaves the scene folder.
    """
    p = Path(path)
    data = read_json_object(p, "transforms file")
    frames_in = data.get("frames")
    if not isinstance(frames_in, list) or not frames_in:
        raise ValueError(f"{str(p)!r} must have a non-empty 'frames' list")
    root = p.parent
    base = _intrinsics(data, {}, str(p.name))
    frames = []
    size0: tuple[int, int] | None = None
    for i, fr in enumerate(frames_in):
        where = f"{p.name} frame {i}"
        if not isinstance(fr, dict):
            raise ValueError(f"{where} must be an object")
        for key in ("file_path", "transform_matrix"):
            if key not in fr:
                raise ValueError(f"{where} is missing the key {key!r}")
        if not isinstance(fr["file_path"], str) or not fr["file_path"]:
            raise ValueError(f"{where} file_path must be a non-empty string")
        try:
            c2w = np.asarray(fr["transform_matrix"], dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{where} transform_matrix must be a 4x4 array of numbers") from None
        if c2w.shape == (3, 4):
            c2w = np.vstack([c2w, [0, 0, 0, 1]])
        if c2w.shape != (4, 4) or not np.isfinite(c2w).all():
            raise ValueError(
                f"{where} transform_matrix must be a finite 4x4 matrix; got {c2w.shape}"
            )
        time = _number(fr.get("time", 0.0), f"{where} time")
        if not 0.0 <= time <= 1.0:
            raise ValueError(f"{where} time must be in [0, 1]; got {time}")
        intr = _intrinsics(fr, base, where)
        image_path = _resolve_image(root, fr["file_path"], where)
        if check_images and not image_path.is_file():
            raise FileNotFoundError(f"{where}: image file not found: {str(image_path)!r}")
        if "w" in intr and "h" in intr:
            fsize = (int(intr["w"]), int(intr["h"]))
        elif size0 is not None:
            fsize = size0  # one size per split; load_split_images checks every image
        elif image_path.is_file():
            fsize = image_size(image_path)
        else:
            fb = _fallback_size(p, size)
            if fb is None:
                raise ValueError(
                    f"{where}: image size unknown (no 'w'/'h', no image, no training split;"
                    " give the size)"
                )
            fsize = fb
        if fsize[0] <= 0 or fsize[1] <= 0:
            raise ValueError(f"{where} image size must be positive; got {fsize}")
        if size0 is None:
            size0 = fsize
        elif fsize != size0:
            raise ValueError(f"{where} image size {fsize} differs from the first frame's {size0}")
        size_ = fsize
        view = fr.get("view")
        frames.append(
            SceneFrame(
                file_path=fr["file_path"],
                image_path=image_path,
                camera=_camera(intr, c2w, size_, where),
                time=time,
                view=int(view) if isinstance(view, int) and not isinstance(view, bool) else None,
                depth_path=_extra_path(root, fr, "depth_file_path", where),
                flow_path=_extra_path(root, fr, "flow_file_path", where),
            )
        )
    assert size0 is not None
    meta = {k: v for k, v in data.items() if k != "frames"}
    return SceneSplit(p, tuple(frames), size0[0], size0[1], meta)


def _extra_path(root: Path, fr: dict, key: str, where: str) -> Path | None:
    if key not in fr:
        return None
    if not isinstance(fr[key], str) or not fr[key]:
        raise ValueError(f"{where} {key} must be a non-empty string")
    return safe_path(root, fr[key], where)


def read_rgba(path: Path) -> np.ndarray:
    """An image file as float32 RGBA in [0, 1] (alpha 1 where the file has none)."""
    import cv2

    data = np.fromfile(path, dtype=np.uint8) if path.is_file() else None
    if data is None:
        raise FileNotFoundError(f"no such image file: {str(path)!r}")
    if data.size == 0:
        raise ValueError(f"{str(path)!r} is empty")
    raw = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise ValueError(f"{str(path)!r} is not a readable image (corrupt or unsupported format)")
    scale = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}.get(raw.dtype, 1.0)
    img = raw.astype(np.float32) / scale
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.shape[2] == 3:
        img = np.concatenate([img[..., ::-1], np.ones_like(img[..., :1])], axis=2)
    elif img.shape[2] == 4:
        img = np.concatenate([img[..., 2::-1], img[..., 3:]], axis=2)
    else:
        raise ValueError(f"{str(path)!r} has {img.shape[2]} channels; expected 1, 3 or 4")
    if not np.isfinite(img).all():
        raise ValueError(f"{str(path)!r} holds NaN or infinite values")
    return np.clip(img, 0.0, 1.0)


def load_split_images(
    split: SceneSplit,
    *,
    background: tuple[float, float, float] = (1.0, 1.0, 1.0),
    size: tuple[int, int] | None = None,
) -> np.ndarray:
    """Read every image of a split as float32 RGB, RGBA composited on `background`.

    Parameters
    ----------
    split : SceneSplit
    background : tuple of float, default white
        ``rgb * alpha + background * (1 - alpha)``, as D-NeRF evaluates its scenes.
    size : (int, int), optional
        ``(height, width)`` to downscale to (area averaging); the split's size otherwise.

    Returns
    -------
    ndarray of shape (F, H, W, 3), float32

    Raises
    ------
    ValueError
        If an image's size differs from the split's.
    """
    import cv2

    h, w = (split.height, split.width) if size is None else (int(size[0]), int(size[1]))
    bg = np.asarray(background, dtype=np.float32).reshape(3)
    out = np.empty((len(split.frames), h, w, 3), dtype=np.float32)
    for i, fr in enumerate(split.frames):
        img = read_rgba(fr.image_path)
        if img.shape[:2] != (split.height, split.width):
            raise ValueError(
                f"image {str(fr.image_path)!r} has size {img.shape[1]}x{img.shape[0]}; "
                f"expected {split.width}x{split.height} like the other frames"
            )
        rgb = img[..., :3] * img[..., 3:] + bg * (1.0 - img[..., 3:])
        if (h, w) != rgb.shape[:2]:
            rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
        out[i] = rgb
    return out


def read_scene_points(split: SceneSplit) -> tuple[np.ndarray, np.ndarray] | None:
    """The point cloud shipped with a scene, as nerfstudio finds it ([2]_).

    Looked for, in order: the PLY named by ``ply_file_path`` in the transforms file,
    ``points3D.ply`` / ``sparse_pc.ply`` beside it, a COLMAP text model's
    ``points3D.txt`` (in the folder, ``sparse/0/`` or ``colmap/sparse/0/``).

    Returns
    -------
    (points (P, 3), colors (P, 3) in [0, 1]) or None
        Colours are grey where the file has none.
    """
    root = split.path.parent
    cands: list[Path] = []
    if isinstance(split.meta.get("ply_file_path"), str):
        cands.append(safe_path(root, split.meta["ply_file_path"], split.path.name))
    cands += [root / "points3D.ply", root / "sparse_pc.ply"]
    for q in cands:
        if q.is_file():
            from motion4d.io.ply import read_ply_vertices

            tab = read_ply_vertices(q)
            if not all(k in tab for k in "xyz"):
                raise ValueError(f"{str(q)!r} has no x, y, z vertex properties")
            pts = np.column_stack([tab[k] for k in "xyz"]).astype(np.float64)
            if all(k in tab for k in ("red", "green", "blue")):
                col = np.column_stack([tab[k] for k in ("red", "green", "blue")]) / 255.0
            else:
                col = np.full_like(pts, 0.5)
            return _check_cloud(pts, col, q)
    for sub in ("", "sparse/0", "colmap/sparse/0"):
        q = root / sub / "points3D.txt"
        if q.is_file():
            return _read_colmap_points(q)
    return None


def _check_cloud(pts: np.ndarray, col: np.ndarray, q: Path) -> tuple[np.ndarray, np.ndarray]:
    if len(pts) < 2 or not np.isfinite(pts).all():
        raise ValueError(f"{str(q)!r} must hold at least 2 finite points")
    return pts, np.clip(col.astype(np.float64), 0.0, 1.0)


def _read_colmap_points(q: Path) -> tuple[np.ndarray, np.ndarray]:
    """COLMAP ``points3D.txt``: ``POINT3D_ID X Y Z R G B ERROR TRACK[]`` per line."""
    rows = []
    for line in q.read_text(encoding="utf-8", errors="replace").splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        parts = line.split()
        try:
            rows.append([float(v) for v in parts[1:7]])
        except ValueError:
            raise ValueError(f"{str(q)!r}: bad points3D line {line[:40]!r}") from None
        if len(rows[-1]) != 6:
            raise ValueError(f"{str(q)!r}: bad points3D line {line[:40]!r}")
    arr = np.array(rows, dtype=np.float64).reshape(-1, 6)
    return _check_cloud(arr[:, :3], arr[:, 3:] / 255.0, q)


def write_transforms(
    path: str | os.PathLike[str],
    frames: list[dict[str, Any]],
    camera: Camera,
    **meta: Any,
) -> None:
    """Write a ``transforms_*.json`` file atomically.

    Parameters
    ----------
    path : path-like
        Output JSON file.
    frames : list of dict
        Each with ``file_path``, ``camera`` (a `Camera`, converted to an OpenGL
        camera-to-world ``transform_matrix``), ``time`` and any extra keys.
    camera : Camera
        Gives the shared intrinsics (``camera_angle_x``, ``fl_x`` ... ``h``).
    **meta
        Extra top-level keys (JSON-serialisable).
    """
    from motion4d.geometry.camera import camera_to_c2w

    k = camera.K
    out: dict[str, Any] = {
        "camera_angle_x": 2.0 * math.atan(0.5 * camera.width / k[0, 0]),
        "fl_x": float(k[0, 0]),
        "fl_y": float(k[1, 1]),
        "cx": float(k[0, 2]),
        "cy": float(k[1, 2]),
        "w": camera.width,
        "h": camera.height,
        **meta,
        "frames": [],
    }
    for fr in frames:
        entry = {k2: v for k2, v in fr.items() if k2 != "camera"}
        entry["transform_matrix"] = camera_to_c2w(fr["camera"], convention="opengl").tolist()
        out["frames"].append(entry)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(out, indent=1), encoding="utf-8")
