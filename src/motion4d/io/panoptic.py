"""Multi-view dynamic scenes in the Dynamic 3D Gaussians / CMU Panoptic layout ([1]_, [2]_).

A scene folder holds ``train_meta.json`` and ``test_meta.json`` and the images under
``ims/``. Each meta file has the image size ``w``, ``h`` and, per time step, parallel
lists ``k`` (3x3 intrinsics per camera), ``w2c`` (4x4 world-to-camera, OpenCV axes:
x right, y down, z forward), ``fn`` (image path under ``ims/``) and ``cam_id``. Times
are the step indices normalised to [0, 1]. ``init_pt_cld.npz`` (array ``data``: x, y,
z, r, g, b, ...) is the scene's point cloud when present.

The frames come back as `motion4d.io.scene.SceneSplit`, like the D-NeRF reader's.

References
----------
.. [1] J. Luiten, G. Kopanas, B. Leibe, D. Ramanan, "Dynamic 3D Gaussians: Tracking
   by Persistent Dynamic View Synthesis", 3DV 2024 (the data layout).
.. [2] H. Joo et al., "Panoptic Studio: A Massively Multiview System for Social Motion
   Capture", ICCV 2015.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from motion4d.io.scene import SceneFrame, SceneSplit, read_json_object, safe_path
from motion4d.types import Camera

__all__ = ["read_panoptic", "read_panoptic_points"]


def _matrix(value: object, shape: tuple[int, int], where: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a {shape[0]}x{shape[1]} array of numbers") from None
    if m.shape != shape or not np.isfinite(m).all():
        raise ValueError(f"{where} must be a finite {shape[0]}x{shape[1]} matrix; got {m.shape}")
    return m


def read_panoptic(path: str | os.PathLike[str], *, check_images: bool = True) -> SceneSplit:
    """Read one ``*_meta.json`` file of the Dynamic 3D Gaussians layout.

    Parameters
    ----------
    path : path-like
        ``train_meta.json`` or ``test_meta.json``; images are under ``ims/`` beside it.
    check_images : bool, default True
        Require every image file to exist.

    Returns
    -------
    SceneSplit

    Raises
    ------
    FileNotFoundError
        If the file (or, with `check_images`, an image) is missing.
    ValueError
        If the JSON is malformed, the per-time lists disagree in length, a matrix is
        not finite / rigid, or a path leaves the scene folder.
    """
    p = Path(path)
    data = read_json_object(p, "meta file")
    for key in ("w", "h", "k", "w2c", "fn", "cam_id"):
        if key not in data:
            raise ValueError(f"{p.name} is missing the key {key!r}")
    w, h = data["w"], data["h"]
    if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (w, h)):
        raise ValueError(f"{p.name} w and h must be positive integers; got {w!r}, {h!r}")
    lists = {k: data[k] for k in ("k", "w2c", "fn", "cam_id")}
    if not all(isinstance(v, list) for v in lists.values()):
        raise ValueError(f"{p.name} k, w2c, fn and cam_id must be lists (one entry per time)")
    num_t = {k: len(v) for k, v in lists.items()}
    if len(set(num_t.values())) != 1 or num_t["fn"] == 0:
        raise ValueError(f"{p.name} per-time lists disagree in length or are empty: {num_t}")
    steps = num_t["fn"]
    root = p.parent
    ims = root / "ims"
    frames = []
    for ti in range(steps):
        row = {k: v[ti] for k, v in lists.items()}
        if not all(isinstance(v, list) for v in row.values()):
            raise ValueError(f"{p.name} time {ti}: entries must be lists (one per camera)")
        lens = {k: len(v) for k, v in row.items()}
        if len(set(lens.values())) != 1:
            raise ValueError(f"{p.name} time {ti}: k, w2c, fn, cam_id lengths disagree: {lens}")
        time = ti / (steps - 1) if steps > 1 else 0.0
        for ci in range(lens["fn"]):
            where = f"{p.name} time {ti} camera {ci}"
            K = _matrix(row["k"][ci], (3, 3), f"{where} k")
            w2c = _matrix(row["w2c"][ci], (4, 4), f"{where} w2c")
            rot = w2c[:3, :3]
            if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-3) or np.linalg.det(rot) < 0:
                raise ValueError(f"{where} w2c is not a rigid transform")
            u, _, vt = np.linalg.svd(rot)
            fn = row["fn"][ci]
            if not isinstance(fn, str) or not fn:
                raise ValueError(f"{where} fn must be a non-empty string")
            img = safe_path(ims, fn, where)
            if check_images and not img.is_file():
                raise FileNotFoundError(f"{where}: image file not found: {str(img)!r}")
            cid = row["cam_id"][ci]
            if not isinstance(cid, int) or isinstance(cid, bool):
                raise ValueError(f"{where} cam_id must be an integer; got {cid!r}")
            cam = Camera(K=K, R=u @ vt, t=w2c[:3, 3].copy(), width=w, height=h)
            frames.append(SceneFrame(fn, img, cam, time, view=cid))
    meta = {k: v for k, v in data.items() if k not in ("k", "w2c", "fn", "cam_id")}
    return SceneSplit(p, tuple(frames), w, h, meta)


def read_panoptic_points(folder: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray] | None:
    """``init_pt_cld.npz`` of a scene folder: (points (P, 3), colours (P, 3)) or None."""
    q = Path(folder) / "init_pt_cld.npz"
    if not q.is_file():
        return None
    try:
        with (
            open(q, "rb") as fh,
            np.load(fh, allow_pickle=False) as z,
        ):
            arr = np.asarray(z["data"], dtype=np.float64)
    except (ValueError, OSError, KeyError) as err:
        raise ValueError(f"{str(q)!r} is not a readable point cloud ({err})") from None
    if arr.ndim != 2 or arr.shape[1] < 6 or len(arr) < 2 or not np.isfinite(arr[:, :6]).all():
        raise ValueError(f"{str(q)!r} data must be a finite (P, >= 6) array")
    col = arr[:, 3:6]
    if col.max() > 1.0:
        col = col / 255.0
    return arr[:, :3], np.clip(col, 0.0, 1.0)
