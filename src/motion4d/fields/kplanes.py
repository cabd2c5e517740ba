"""The ``kplanes`` model: a space-time radiance field on factorised feature planes.

K-planes [1]_ (and HexPlane [2]_): the scene at ``(x, y, z, t)`` is decoded by a tiny
MLP from the Hadamard product of features read from six planes, here split into a
static branch (three space planes) and a dynamic branch (three space and three
space-time planes) whose densities add along each ray
(`motion4d.fields._common.FieldModel`). Volume rendering samples rays inside a
contracted scene (mip-NeRF 360) and skips empty space with an occupancy grid
(`motion4d.fields.rendering`). The losses of the lecture's dynamic NeRFs (NeRF-T /
DyNeRF [3]_): photometric MSE; the L1 error of inverse depth where the scene has depth;
an empty-space loss (opacity in front of the depth surface, or along rays showing the
background colour); a static-scene loss (L1 opacity of the dynamic branch, so the
static branch explains the background); plane total variation and time smoothness
([1]_ section 3.2). Rendering at a time between training times interpolates the
space-time planes linearly along t.

Particles (`means_at`, the ``trajectories.npz`` of fit4d): a radiance field has no
correspondence over time. ``kplanes`` exports, at each time, the expected surface points
of a fixed set of training rays (rays of the first training time whose surface lies in
the core of the scene): row ``i`` is always the same camera ray, *not* the same material
point, so these are per-time surface samples, not trajectories. Use ``nsff`` for
flow-advected particles.

References
----------
.. [1] S. Fridovich-Keil, G. Meanti, F. Warburg, B. Recht, A. Kanazawa, "K-Planes:
   Explicit Radiance Fields in Space, Time, and Appearance", CVPR 2023.
.. [2] A. Cao, J. Johnson, "HexPlane: A Fast Representation for Dynamic Scenes",
   CVPR 2023.
.. [3] T. Li et al., "Neural 3D Video Synthesis from Multi-view Video", CVPR 2022
   (DyNeRF).
"""

from __future__ import annotations

import numpy as np

from motion4d.fields._common import FieldModel
from motion4d.fourd.model import MODELS

__all__ = ["KPlanes"]


class KPlanes(FieldModel):
    """Space-time radiance field on K-planes (see the module docstring)."""

    model_type = "kplanes"

    def means_at(self, t: float) -> np.ndarray:
        """Per-time surface samples of the reference rays (no correspondence over time)."""
        return self.surface_points(self.check_time(t)).numpy().astype(np.float32)


MODELS.register(
    "kplanes",
    KPlanes,
    summary="K-planes space-time radiance field (static + dynamic planes, CPU volume rendering)",
)
