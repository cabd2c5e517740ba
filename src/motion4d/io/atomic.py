"""Atomic output: write to a temporary file beside the target, then rename."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_dir", "atomic_path", "check_output_path"]


def check_output_path(path: str | os.PathLike[str], name: str = "output") -> Path:
    """Return `path` as a Path after checking that its directory exists.

    Raises
    ------
    ValueError
        If the parent directory is missing or `path` is an existing directory.
    """
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{name} path {str(p)!r} is a directory; expected a file path")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{name} directory does not exist: {str(parent)!r}")
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], name: str = "output") -> Iterator[Path]:
    """Yield a temporary path that replaces `path` only if the block succeeds.

    The temporary file lives in the target's directory (so the final
    ``os.replace`` is atomic) and keeps the target's suffix (so writers that
    choose a format by extension still work). On any exception it is removed
    and the target is left untouched.

    Parameters
    ----------
    path : path-like
        Final output file.
    name : str
        Name used in error messages.

    Yields
    ------
    Path
        Where to write.
    """
    target = check_output_path(path, name)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{target.stem}.", suffix=f".part{target.suffix}", dir=target.parent or "."
    )
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600: give outputs the usual mode
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike[str], name: str = "output folder") -> Iterator[Path]:
    """Yield a temporary folder that becomes `path` only if the block succeeds.

    The folder is made beside the target (so the final ``os.replace`` is atomic); on any
    exception it is removed and nothing appears under the target's name.

    Raises
    ------
    ValueError
        If `path` exists and is not an empty folder, or its parent is missing.
    """
    import shutil

    target = Path(path)
    if target.exists() and (not target.is_dir() or any(target.iterdir())):
        raise ValueError(f"{name} {str(target)!r} exists and is not empty")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"output directory does not exist: {str(parent)!r}")
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=parent))
    try:
        yield tmp
        if target.exists():
            target.rmdir()
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
