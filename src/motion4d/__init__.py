"""motion4d: recover, segment and model motion in video.

Subpackages are imported lazily, so ``import motion4d`` stays light (no cv2,
numba or torch at import time)::

    import motion4d
    flow = motion4d.flow.estimate_flow(frame0, frame1)
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_SUBPACKAGES = ("io", "synth", "flow", "geometry", "track", "segment", "sfm", "fourd", "apps")

__all__ = ["__version__", *_SUBPACKAGES]


def __getattr__(name: str) -> Any:
    if name in _SUBPACKAGES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'motion4d' has no attribute {name!r}")
