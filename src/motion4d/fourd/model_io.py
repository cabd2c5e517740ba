"""Model files: one ``.npz`` per model, tagged with its type, written atomically.

A model file holds ``model_type`` (the registry name, e.g. ``"static"``), ``format``
(the file layout version), ``meta`` (JSON: scene, size, background, training times,
fit settings) and the model's arrays under the names the model chooses; Gaussian sets
use gsplat's parameter names (`motion4d.fourd.gaussians.PARAM_NAMES`), prefixed when a
model holds several. `read_model_file` refuses files that are not motion4d models, are
of another type than expected, or hold NaN / inf.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from motion4d.io.atomic import atomic_path

__all__ = ["FORMAT_VERSION", "model_type_of", "read_model_file", "write_model_file"]

FORMAT_VERSION = 2
_RESERVED = ("model_type", "format", "meta")


def write_model_file(
    path: str | os.PathLike[str], model_type: str, arrays: dict[str, np.ndarray], meta: dict
) -> None:
    """Write a model file atomically (never a half-written file).

    Raises
    ------
    ValueError
        If an array name is reserved or `meta` is not JSON-serialisable.
    """
    bad = [k for k in arrays if k in _RESERVED]
    if bad:
        raise ValueError(f"array names {bad} are reserved in model files")
    try:
        text = json.dumps(meta)
    except TypeError as err:
        raise ValueError(f"model meta is not JSON-serialisable: {err}") from None
    with atomic_path(path, "model") as tmp, open(tmp, "wb") as fh:
        np.savez(
            fh,
            model_type=np.array(model_type),
            format=np.array(FORMAT_VERSION),
            meta=np.array(text),
            **{k: np.asarray(v) for k, v in arrays.items()},
        )


def _open(path: str | os.PathLike[str]) -> tuple[Path, dict[str, np.ndarray]]:
    p = Path(path)
    if p.is_dir():
        p = p / "model.npz"
    if not p.is_file():
        raise FileNotFoundError(f"no such model file: {str(p)!r}")
    try:
        with (
            open(p, "rb") as fh,
            np.load(fh, allow_pickle=False) as z,
        ):
            data = {k: z[k] for k in z.files}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as err:
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{str(p)!r} is not a motion4d model file ({msg})") from None
    if "model_type" not in data:
        raise ValueError(f"{str(p)!r} is not a motion4d model file (no model_type)")
    return p, data


def model_type_of(path: str | os.PathLike[str]) -> str:
    """The ``model_type`` tag of a model file (or of ``DIR/model.npz``)."""
    return str(_open(path)[1]["model_type"])


def read_model_file(
    path: str | os.PathLike[str], expected: str | None = None
) -> tuple[str, dict[str, np.ndarray], dict]:
    """Read a model file (or ``DIR/model.npz``).

    Parameters
    ----------
    path : path-like
    expected : str, optional
        Required model type.

    Returns
    -------
    model_type : str
    arrays : dict of ndarray
    meta : dict

    Raises
    ------
    FileNotFoundError
        If the file is missing.
    ValueError
        If it is not a motion4d model file, is of another type than `expected`, or an
        array holds NaN / inf.
    """
    p, data = _open(path)
    kind = str(data["model_type"])
    if expected is not None and kind != expected:
        raise ValueError(f"{str(p)!r} holds a {kind!r} model; expected {expected!r}")
    try:
        meta = json.loads(str(data["meta"])) if "meta" in data else {}
    except json.JSONDecodeError:
        raise ValueError(f"{str(p)!r} has corrupt metadata") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{str(p)!r} has corrupt metadata")
    arrays = {k: v for k, v in data.items() if k not in _RESERVED}
    for k, v in arrays.items():
        if v.dtype.kind == "f" and not np.isfinite(v).all():
            raise ValueError(f"{str(p)!r}: model array {k!r} holds NaN or inf")
    return kind, arrays, meta
