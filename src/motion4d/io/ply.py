"""The standard 3D Gaussian Splatting PLY layout, read and written with numpy.

One ``vertex`` element with float32 properties, binary little endian, in the
order written by the reference implementation of [1]_ so that existing splat
viewers open the files: ``x y z nx ny nz f_dc_0 f_dc_1 f_dc_2 f_rest_0 ...
opacity scale_0 scale_1 scale_2 rot_0 rot_1 rot_2 rot_3``. Opacities are stored
as logits, scales as logarithms, rotations as (w, x, y, z) quaternions; the
``f_rest_*`` coefficients are channel-major (all red coefficients, then green,
then blue).

References
----------
.. [1] B. Kerbl, G. Kopanas, T. Leimkuehler, G. Drettakis, "3D Gaussian Splatting
   for Real-Time Radiance Field Rendering", ACM Transactions on Graphics 42(4), 2023.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from motion4d.io.atomic import atomic_path

__all__ = [
    "GaussianPly",
    "read_gaussian_ply",
    "read_ply_vertices",
    "read_point_ply",
    "write_gaussian_ply",
    "write_point_ply",
]

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "<i2",
    "int16": "<i2",
    "ushort": "<u2",
    "uint16": "<u2",
    "int": "<i4",
    "int32": "<i4",
    "uint": "<u4",
    "uint32": "<u4",
    "float": "<f4",
    "float32": "<f4",
    "double": "<f8",
    "float64": "<f8",
}
_MAX_HEADER = 1 << 16


@dataclass(frozen=True)
class GaussianPly:
    """Raw (pre-activation) parameters of N Gaussians as stored in the PLY file.

    Attributes
    ----------
    means : ndarray of shape (N, 3), float32
    sh_dc : ndarray of shape (N, 3), float32
        Degree-0 SH coefficients (``f_dc_*``).
    sh_rest : ndarray of shape (N, K, 3), float32
        Higher-order coefficients, K = 0, 3, 8 or 15.
    opacity_logits : ndarray of shape (N,), float32
    log_scales : ndarray of shape (N, 3), float32
    quats : ndarray of shape (N, 4), float32
        (w, x, y, z), not necessarily normalised.
    """

    means: np.ndarray
    sh_dc: np.ndarray
    sh_rest: np.ndarray
    opacity_logits: np.ndarray
    log_scales: np.ndarray
    quats: np.ndarray

    def __post_init__(self) -> None:
        n = np.asarray(self.means).shape[0] if np.asarray(self.means).ndim == 2 else -1
        want = {
            "means": (n, 3),
            "sh_dc": (n, 3),
            "opacity_logits": (n,),
            "log_scales": (n, 3),
            "quats": (n, 4),
        }
        for name, shape in want.items():
            arr = np.asarray(getattr(self, name), dtype=np.float32)
            if arr.shape != shape:
                raise ValueError(f"{name} must have shape {shape}; got {arr.shape}")
            object.__setattr__(self, name, arr)
        rest = np.asarray(self.sh_rest, dtype=np.float32)
        if (
            rest.ndim != 3
            or rest.shape[0] != n
            or rest.shape[2] != 3
            or rest.shape[1]
            not in (
                0,
                3,
                8,
                15,
            )
        ):
            raise ValueError(
                f"sh_rest must have shape ({n}, K, 3), K in 0, 3, 8, 15; got {rest.shape}"
            )
        object.__setattr__(self, "sh_rest", rest)

    @property
    def num_gaussians(self) -> int:
        """N."""
        return int(self.means.shape[0])


def _names(k: int) -> list[str]:
    return (
        ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
        + [f"f_rest_{i}" for i in range(3 * k)]
        + ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    )


def write_gaussian_ply(path: str | os.PathLike[str], gaussians: GaussianPly) -> None:
    """Write Gaussians in the 3DGS PLY layout, atomically.

    Parameters
    ----------
    path : path-like
    gaussians : GaussianPly
    """
    g = gaussians
    n, k = g.num_gaussians, g.sh_rest.shape[1]
    names = _names(k)
    cols = np.concatenate(
        [
            g.means,
            np.zeros((n, 3), np.float32),
            g.sh_dc,
            g.sh_rest.transpose(0, 2, 1).reshape(n, 3 * k),
            g.opacity_logits[:, None],
            g.log_scales,
            g.quats,
        ],
        axis=1,
    ).astype("<f4")
    header = "ply\nformat binary_little_endian 1.0\n"
    header += f"element vertex {n}\n" + "".join(f"property float {nm}\n" for nm in names)
    header += "end_header\n"
    with atomic_path(path) as tmp:
        tmp.write_bytes(header.encode("ascii") + np.ascontiguousarray(cols).tobytes())


def read_ply_vertices(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """The ``vertex`` element of a PLY file (binary little/big endian or ASCII) by property.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If it is not a PLY file, has list properties, or its body is truncated.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no such PLY file: {str(p)!r}")
    data = p.read_bytes()
    if not data.startswith(b"ply\n") and not data.startswith(b"ply\r\n"):
        raise ValueError(f"{str(p)!r} is not a PLY file (missing 'ply' magic)")
    end = data.find(b"end_header", 0, _MAX_HEADER)
    if end < 0:
        raise ValueError(f"{str(p)!r}: PLY header has no end_header")
    nl = data.find(b"\n", end)
    if nl < 0:
        raise ValueError(f"{str(p)!r}: PLY header is truncated")
    try:
        lines = data[:end].decode("ascii").replace("\r", "").split("\n")
    except UnicodeDecodeError:
        raise ValueError(f"{str(p)!r}: PLY header is not ASCII") from None
    body = data[nl + 1 :]
    fmt, elements, current = None, [], None
    for line in lines[1:]:
        parts = line.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        if parts[0] == "format" and len(parts) >= 2:
            fmt = parts[1]
        elif parts[0] == "element" and len(parts) == 3:
            try:
                count = int(parts[2])
            except ValueError:
                raise ValueError(f"{str(p)!r}: bad element count {parts[2]!r}") from None
            if count < 0:
                raise ValueError(f"{str(p)!r}: negative element count")
            current = [parts[1], count, []]
            elements.append(current)
        elif parts[0] == "property" and current is not None:
            if len(parts) != 3 or parts[1] == "list":
                raise ValueError(f"{str(p)!r}: unsupported PLY property {line!r}")
            if parts[1] not in _PLY_TYPES:
                raise ValueError(f"{str(p)!r}: unknown PLY type {parts[1]!r}")
            current[2].append((parts[2], _PLY_TYPES[parts[1]]))
        else:
            raise ValueError(f"{str(p)!r}: unexpected PLY header line {line!r}")
    if fmt not in ("binary_little_endian", "binary_big_endian", "ascii"):
        raise ValueError(f"{str(p)!r}: unsupported PLY format {fmt!r}")
    if not elements or elements[0][0] != "vertex":
        raise ValueError(f"{str(p)!r}: the first PLY element must be 'vertex'")
    _, n, props = elements[0]
    names = [nm for nm, _ in props]
    if len(set(names)) != len(names):
        raise ValueError(f"{str(p)!r}: duplicate PLY property names")
    if fmt == "ascii":
        try:
            flat = np.array(body.decode("ascii").split()[: n * len(props)], dtype=np.float64)
        except (UnicodeDecodeError, ValueError):
            raise ValueError(f"{str(p)!r}: PLY ASCII body is not numeric") from None
        if flat.size < n * len(props):
            raise ValueError(f"{str(p)!r}: PLY body is truncated")
        table = {nm: flat.reshape(n, len(props))[:, i] for i, nm in enumerate(names)}
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        dtype = np.dtype([(nm, order + t.lstrip("<")) for nm, t in props])
        if len(body) < n * dtype.itemsize:
            raise ValueError(
                f"{str(p)!r}: PLY body is truncated ({len(body)} bytes for {n} vertices of "
                f"{dtype.itemsize} bytes)"
            )
        rec = np.frombuffer(body, dtype=dtype, count=n)
        table = {nm: rec[nm] for nm in names}
    return table


def read_gaussian_ply(path: str | os.PathLike[str]) -> GaussianPly:
    """Read a 3DGS PLY file (binary little/big endian or ASCII).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If it is not a PLY file, lacks a required property, or its body is truncated.
    """
    p = Path(path)
    table = read_ply_vertices(p)
    names = list(table)
    n = len(next(iter(table.values()))) if table else 0
    rest_names = sorted(
        (nm for nm in names if nm.startswith("f_rest_")),
        key=lambda s: int(s[7:]) if s[7:].isdigit() else -1,
    )
    k3 = len(rest_names)
    if k3 % 3 or k3 // 3 not in (0, 3, 8, 15) or rest_names != [f"f_rest_{i}" for i in range(k3)]:
        raise ValueError(
            f"{str(p)!r}: f_rest_* properties must be f_rest_0..f_rest_(3K-1), K in 0, 3, 8, 15"
        )
    required = [nm for nm in _names(k3 // 3) if nm not in ("nx", "ny", "nz")]
    missing = [nm for nm in required if nm not in names]
    if missing:
        raise ValueError(f"{str(p)!r}: PLY is missing the properties {', '.join(missing)}")
    col = lambda *ks: np.stack([np.asarray(table[k], np.float32) for k in ks], axis=1)  # noqa: E731
    k = k3 // 3
    rest = col(*rest_names).reshape(n, 3, k).transpose(0, 2, 1) if k else np.zeros((n, 0, 3))
    out = GaussianPly(
        means=col("x", "y", "z"),
        sh_dc=col("f_dc_0", "f_dc_1", "f_dc_2"),
        sh_rest=rest,
        opacity_logits=np.asarray(table["opacity"], np.float32),
        log_scales=col("scale_0", "scale_1", "scale_2"),
        quats=col("rot_0", "rot_1", "rot_2", "rot_3"),
    )
    for name in ("means", "sh_dc", "sh_rest", "opacity_logits", "log_scales", "quats"):
        if not np.isfinite(getattr(out, name)).all():
            raise ValueError(f"{str(p)!r}: PLY property {name} holds NaN or infinite values")
    return out


def write_point_ply(
    path: str | os.PathLike[str], points: np.ndarray, colors: np.ndarray | None = None
) -> None:
    """Write a coloured point cloud as a binary PLY file, atomically.

    The layout (``x y z`` float, ``red green blue`` uchar) is the one COLMAP, MeshLab
    and nerfstudio's ``ply_file_path`` initialisation read.

    Parameters
    ----------
    path : path-like
    points : ndarray of shape (N, 3)
        Finite coordinates.
    colors : ndarray of shape (N, 3), optional
        uint8, or float in [0, 1]; grey when omitted.

    Raises
    ------
    ValueError
        If the shapes disagree or a coordinate is not finite.
    """
    xyz = np.asarray(points, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3); got {xyz.shape}")
    if not np.isfinite(xyz).all():
        raise ValueError("points must be finite; got NaN or infinite coordinates")
    n = xyz.shape[0]
    if colors is None:
        rgb = np.full((n, 3), 128, np.uint8)
    else:
        c = np.asarray(colors)
        if c.shape != (n, 3):
            raise ValueError(f"colors must have shape ({n}, 3) like points; got {c.shape}")
        rgb = c if c.dtype == np.uint8 else np.clip(np.rint(c * 255.0), 0, 255).astype(np.uint8)
    rec = np.empty(
        n, dtype=[(k, "<f4") for k in "xyz"] + [(k, "u1") for k in ("red", "green", "blue")]
    )
    for i, k in enumerate("xyz"):
        rec[k] = xyz[:, i]
    for i, k in enumerate(("red", "green", "blue")):
        rec[k] = rgb[:, i]
    header = "ply\nformat binary_little_endian 1.0\n" + f"element vertex {n}\n"
    header += "".join(f"property float {k}\n" for k in "xyz")
    header += "".join(f"property uchar {k}\n" for k in ("red", "green", "blue"))
    header += "end_header\n"
    with atomic_path(path) as tmp:
        tmp.write_bytes(header.encode("ascii") + rec.tobytes())


def read_point_ply(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray | None]:
    """Read the vertices of a PLY point cloud (e.g. one written by `write_point_ply`).

    Returns
    -------
    points : ndarray of shape (N, 3), float64
    colors : ndarray of shape (N, 3), uint8, or None
        When the file has ``red green blue``.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If it is not a PLY file, lacks ``x y z``, is truncated or holds non-finite points.
    """
    p = Path(path)
    table = read_ply_vertices(p)
    missing = [k for k in "xyz" if k not in table]
    if missing:
        raise ValueError(f"{str(p)!r}: PLY is missing the properties {', '.join(missing)}")
    xyz = np.stack([np.asarray(table[k], np.float64) for k in "xyz"], axis=1)
    if not np.isfinite(xyz).all():
        raise ValueError(f"{str(p)!r}: PLY points hold NaN or infinite values")
    rgb = None
    if all(k in table for k in ("red", "green", "blue")):
        rgb = np.stack([np.asarray(table[k]) for k in ("red", "green", "blue")], axis=1)
        rgb = np.clip(rgb, 0, 255).astype(np.uint8)
    return xyz, rgb
