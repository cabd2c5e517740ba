"""A small reader of the numeric arrays of MATLAB level-5 MAT-files.

`read_numeric_mat` decodes what the Hopkins 155 ``_truth.mat`` files hold (real or
complex numeric and logical arrays, compressed or not) with numpy and zlib only:
``scipy.io.loadmat`` is the general reader, but importing it (scipy.sparse and
scipy's array-API layer) costs about 0.25 s of CPU, a quarter of a one-file
`motion4d segment-tracks` call. Variables of other classes (cells, structs, chars,
sparse, objects) are skipped; a file that is not level 5 (level 4, or the HDF5-based
v7.3) raises `UnsupportedMat`, so callers can fall back to scipy.

References
----------
.. [1] The MathWorks, "MAT-File Format", version 7 (2019), chapter 1 "Level 5 MAT-File
   Format": the 128-byte header, data element tags (and the small data element
   format), miCOMPRESSED and the miMATRIX sub-elements.
"""

from __future__ import annotations

import zlib

import numpy as np

__all__ = ["UnsupportedMat", "read_numeric_mat"]

# miINT8 ... miUINT64 (data types of the data elements, table 1-1 of [1]_)
_MI_DTYPES = {
    1: "i1",
    2: "u1",
    3: "i2",
    4: "u2",
    5: "i4",
    6: "u4",
    7: "f4",
    9: "f8",
    12: "i8",
    13: "u8",
}
_MI_MATRIX = 14
_MI_COMPRESSED = 15
# mxDOUBLE_CLASS ... mxUINT64_CLASS: the numeric array classes (table 1-3 of [1]_)
_MX_NUMERIC = range(6, 16)
_FLAG_COMPLEX = 0x800
_FLAG_LOGICAL = 0x200


class UnsupportedMat(ValueError):
    """The file is not a level-5 MAT-file that `read_numeric_mat` decodes."""


def _elements(buf: bytes, order: str):
    """Yield (type, payload bytes) of the data elements in `buf` ([1]_, tags)."""
    pos = 0
    end = len(buf)
    u4 = np.dtype(order + "u4")
    while pos + 8 <= end:
        first, second = np.frombuffer(buf, u4, 2, pos)
        if first >> 16:  # small data element: type and size in 4 bytes, data in 4 more
            yield int(first & 0xFFFF), buf[pos + 4 : pos + 4 + int(first >> 16)]
            pos += 8
            continue
        kind, size = int(first), int(second)
        start = pos + 8
        if start + size > end:
            raise ValueError("truncated data element")
        yield kind, buf[start : start + size]
        # compressed elements are not padded; the others to a multiple of 8 bytes
        pos = start + size if kind == _MI_COMPRESSED else start + ((size + 7) // 8) * 8


def _numeric(kind: int, payload: bytes, order: str) -> np.ndarray:
    dtype = _MI_DTYPES.get(kind)
    if dtype is None:
        raise ValueError(f"unknown data type {kind}")
    return np.frombuffer(payload, order + dtype)


def _matrix(payload: bytes, order: str) -> tuple[str, np.ndarray | None]:
    """Name and array of an miMATRIX element (None for the classes not decoded)."""
    parts = _elements(payload, order)
    _, flags = next(parts)
    flags_word = int(_numeric(6, flags, order)[0])
    _, dims = next(parts)
    shape = tuple(int(v) for v in _numeric(5, dims, order))
    _, name = next(parts)
    label = name.decode("latin-1")
    cls = flags_word & 0xFF
    if cls not in _MX_NUMERIC:
        return label, None
    kind, real = next(parts)
    values = _numeric(kind, real, order).copy()
    if flags_word & _FLAG_COMPLEX:
        kind, imag = next(parts)
        values = values + 1j * _numeric(kind, imag, order)
    if flags_word & _FLAG_LOGICAL:
        values = values.astype(bool)
    if values.size != int(np.prod(shape)):
        raise ValueError(f"variable {label!r}: {values.size} values for shape {shape}")
    return label, values.reshape(shape, order="F")


def read_numeric_mat(path: str) -> dict[str, np.ndarray]:
    """The numeric (and logical) variables of a level-5 MAT-file, like ``scipy.io.loadmat``.

    Arrays keep MATLAB's shape (at least 2-D) and, as loadmat does by default, the type
    the values are stored in (a double array of small integers may come back as uint8).

    Raises
    ------
    UnsupportedMat
        If the file is not a level-5 MAT-file (too short, level 4, v7.3 / HDF5).
    ValueError
        If a level-5 file is corrupt (truncated, bad compressed data, bad sizes).
    """
    with open(path, "rb") as fh:
        data = fh.read()
    if len(data) < 128 or data[:4] == b"\x00\x00\x00\x00":
        raise UnsupportedMat("not a level-5 MAT-file")
    endian = data[126:128]
    if endian not in (b"IM", b"MI"):
        raise UnsupportedMat("not a level-5 MAT-file (no endian indicator)")
    order = "<" if endian == b"IM" else ">"
    version = int(np.frombuffer(data, order + "u2", 1, 124)[0])
    if version != 0x0100:
        raise UnsupportedMat(f"MAT-file version {version:#06x} (v7.3 / HDF5 is not decoded)")
    out: dict[str, np.ndarray] = {}
    try:
        for kind, payload in _elements(memoryview(data)[128:].tobytes(), order):
            if kind == _MI_COMPRESSED:
                inner = zlib.decompress(payload)
                kind, payload = next(_elements(inner, order))
            if kind != _MI_MATRIX or not payload:
                continue
            name, array = _matrix(payload, order)
            if array is not None:
                out[name] = array
    except (zlib.error, StopIteration) as err:
        raise ValueError(f"corrupt MAT-file: {err or 'truncated element'}") from None
    return out
