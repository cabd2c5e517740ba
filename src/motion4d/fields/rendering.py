"""Rays, scene contraction, ray sampling, the occupancy grid and volume compositing.

Space is contracted as in mip-NeRF 360 [1]_ (eq. 10) around the cameras' common target:
with ``u = (x - centre) / radius``, points with ``|u| <= 1`` keep ``u``, farther ones map
to ``(2 - 1 / |u|) u / |u|``; dividing by 2 gives coordinates in ``[-1, 1]^3`` for the
feature planes, so unbounded backgrounds (a sky, distant walls) fit a bounded grid.

Samples along a ray (`sample_ray`): a few uniform samples from the near plane to the
core sphere, uniform samples inside the core sphere (where the scene is) and samples
linear in disparity from the core sphere to the far plane; stratified jitter while
training; the last sample's interval is unbounded (NeRF's convention), so every ray ends
opaque on the far background. `OccupancyGrid` is the Instant-NGP [2]_ acceleration: a
coarse boolean grid over the contracted cube, refreshed from the field's density,
marks the cells the field is evaluated in; samples in empty cells get zero density
without a field query.

`composite` is the quadrature of the volume rendering integral ([3]_ eq. 3):
``alpha_k = 1 - exp(-sigma_k delta_k)``, ``T_k = prod_{j<k} (1 - alpha_j)``,
``w_k = T_k alpha_k``.

References
----------
.. [1] J. T. Barron, B. Mildenhall, D. Verbin, P. P. Srinivasan, P. Hedman,
   "Mip-NeRF 360: Unbounded Anti-Aliased Neural Radiance Fields", CVPR 2022.
.. [2] T. Mueller, A. Evans, C. Schied, A. Keller, "Instant Neural Graphics Primitives
   with a Multiresolution Hash Encoding", SIGGRAPH 2022 (occupancy grid).
.. [3] B. Mildenhall, P. P. Srinivasan, M. Tancik, J. T. Barron, R. Ramamoorthi, R. Ng,
   "NeRF: Representing Scenes as Neural Radiance Fields for View Synthesis", ECCV 2020.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from motion4d.types import Camera

__all__ = [
    "OccupancyGrid",
    "RaySamples",
    "SceneBox",
    "camera_rays",
    "composite",
    "sample_ray",
]


@dataclass(frozen=True)
class SceneBox:
    """Contraction of world space: `centre`, core `radius`, near and far ray distances."""

    centre: tuple[float, float, float]
    radius: float
    near: float
    far: float

    def contract(self, x: Tensor) -> Tensor:
        """World points (N, 3) -> contracted coordinates in [-1, 1]^3."""
        c = torch.as_tensor(self.centre, dtype=x.dtype)
        u = (x - c) / self.radius
        n = torch.linalg.vector_norm(u, dim=-1, keepdim=True).clamp_min(1e-9)
        far = (2.0 - 1.0 / n) * u / n
        return torch.where(n <= 1.0, u, far) / 2.0

    def to_list(self) -> list[float]:
        """JSON-able form (centre, radius, near, far)."""
        return [*map(float, self.centre), float(self.radius), float(self.near), float(self.far)]

    @classmethod
    def from_list(cls, v: list[float]) -> SceneBox:
        """Inverse of `to_list`."""
        return cls((v[0], v[1], v[2]), v[3], v[4], v[5])

    @classmethod
    def from_cameras(cls, cameras, target: np.ndarray) -> SceneBox:
        """Core sphere at `target`, radius half the mean camera distance to it."""
        centres = np.array([-(c.R.T @ c.t) for c in cameras])
        d = np.linalg.norm(centres - target, axis=1)
        radius = float(max(0.5 * d.mean(), 1e-3))
        return cls(tuple(float(v) for v in target), radius, 0.05 * radius, float(d.max()) * 6.0)


def camera_rays(camera: Camera, pixels: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """World ray origins and directions (N, 3) through pixel centres.

    Directions are scaled to unit camera-z, so the ray parameter is the camera depth.
    `pixels` (N, 2) are (column, row) integer indices; all pixels, row-major, if None.
    """
    if pixels is None:
        ys, xs = torch.meshgrid(
            torch.arange(camera.height), torch.arange(camera.width), indexing="ij"
        )
        pixels = torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=1)
    kinv = torch.as_tensor(np.linalg.inv(camera.K), dtype=torch.float32)
    rt = torch.as_tensor(camera.R.T, dtype=torch.float32)
    uv1 = torch.cat([pixels.float() + 0.5, torch.ones(len(pixels), 1)], dim=1)
    dirs = (uv1 @ kinv.t()) @ rt.t()
    origin = torch.as_tensor(-(camera.R.T @ camera.t), dtype=torch.float32)
    return origin.expand(len(pixels), 3), dirs


@dataclass
class RaySamples:
    """Sample positions along rays: `t` (R, S) ray parameters, `delta` (R, S) lengths."""

    t: Tensor
    delta: Tensor
    points: Tensor  # (R, S, 3) world


def sample_ray(
    box: SceneBox,
    origins: Tensor,
    dirs: Tensor,
    *,
    n_near: int = 8,
    n_core: int = 64,
    n_far: int = 16,
    jitter: bool = False,
) -> RaySamples:
    """Samples: near -> core sphere (uniform), inside the core (uniform), -> far (disparity)."""
    c = torch.as_tensor(box.centre, dtype=origins.dtype)
    oc = origins - c
    a = (dirs * dirs).sum(-1)
    b = 2 * (oc * dirs).sum(-1)
    cc = (oc * oc).sum(-1) - box.radius**2
    disc = (b * b - 4 * a * cc).clamp_min(0.0)
    t_in = ((-b - disc.sqrt()) / (2 * a)).clamp(box.near, box.far)
    t_out = ((-b + disc.sqrt()) / (2 * a)).clamp(box.near, box.far)
    t_out = torch.maximum(t_out, t_in + 1e-4)
    r = len(origins)

    def uniform(lo: Tensor, hi: Tensor, n: int) -> Tensor:
        s = (torch.arange(n, dtype=lo.dtype) + 0.5) / n
        s = s.expand(r, n)
        if jitter:
            s = s + (torch.rand(r, n) - 0.5) / n
        return lo[:, None] + (hi - lo)[:, None] * s

    t_near = uniform(torch.full_like(t_in, box.near), t_in, n_near)
    t_core = uniform(t_in, t_out, n_core)
    d = uniform(1.0 / t_out, torch.full_like(t_out, 1.0 / box.far), n_far)
    t = torch.cat([t_near, t_core, 1.0 / d], dim=1)
    t, _ = torch.sort(t, dim=1)
    edges = torch.cat([t[:, :1], 0.5 * (t[:, 1:] + t[:, :-1]), t[:, -1:]], dim=1)
    delta = (edges[:, 1:] - edges[:, :-1]) * a.sqrt()[:, None]
    # the last sample stands for everything beyond it (NeRF's delta_N = 1e10): what a
    # ray reaches at the far end is opaque, so unseen background gets the far colour
    delta = torch.cat([delta[:, :-1], torch.full_like(delta[:, -1:], 1e10)], dim=1)
    points = origins[:, None, :] + t[..., None] * dirs[:, None, :]
    return RaySamples(t, delta, points)


def composite(sigma: Tensor, delta: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """``(weights (R, S), alpha (R, S), transmittance left (R,))`` of densities along rays."""
    alpha = 1.0 - torch.exp(-sigma * delta)
    trans = torch.cumprod(torch.cat([torch.ones_like(alpha[:, :1]), 1.0 - alpha + 1e-10], 1), 1)
    weights = alpha * trans[:, :-1]
    return weights, alpha, trans[:, -1]


class OccupancyGrid:
    """Boolean grid over the contracted cube; `occupied` looks up points.

    Parameters
    ----------
    resolution : int
        Cells per side.
    threshold : float
        A cell is occupied when its (decayed running maximum of) density times
        `step_size` gives an opacity above this.
    """

    def __init__(self, resolution: int = 64, threshold: float = 0.01, step_size: float = 0.01):
        self.resolution = int(resolution)
        self.threshold = float(threshold)
        self.step_size = float(step_size)
        self.density = torch.full((self.resolution,) * 3, 1e3)  # all occupied at first
        self.allowed = torch.ones((self.resolution,) * 3, dtype=torch.bool)

    def occupied(self, coords: Tensor) -> Tensor:
        """Boolean mask of contracted points (..., 3) in occupied cells."""
        idx = ((coords + 1.0) * 0.5 * self.resolution).long().clamp(0, self.resolution - 1)
        i, j, k = idx[..., 0], idx[..., 1], idx[..., 2]
        cells = self.density[i, j, k]
        return ((1.0 - torch.exp(-cells * self.step_size)) > self.threshold) & self.allowed[i, j, k]

    def restrict(self, coords: Tensor, dilate: int = 1) -> None:
        """Allow only the cells holding contracted points `coords` (N, 3), dilated.

        Used with depth: the surfaces seen at any time bound where the field can be
        non-empty inside the core sphere (the cells in front of them are free space);
        cells outside the core stay allowed.
        """
        n = self.resolution
        idx = ((coords + 1.0) * 0.5 * n).long().clamp(0, n - 1)
        mask = torch.zeros((n,) * 3, dtype=torch.bool)
        mask[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        if dilate > 0:
            m = mask[None, None].float()
            m = torch.nn.functional.max_pool3d(m, 2 * dilate + 1, stride=1, padding=dilate)
            mask = m[0, 0] > 0
        # outside the core sphere (contracted radius 1/2) unseen background is likely:
        # there the cells stay free for the density to decide
        c = (torch.arange(n, dtype=torch.float32) + 0.5) / n * 2 - 1
        r = torch.sqrt(c[:, None, None] ** 2 + c[None, :, None] ** 2 + c[None, None, :] ** 2)
        self.allowed = mask | (r > 0.5)

    def cell_points(self, fraction: float = 1.0) -> tuple[Tensor, Tensor]:
        """Jittered contracted centres of (a random `fraction` of) the cells, and their indices."""
        n = self.resolution
        idx = torch.arange(n**3)
        if fraction < 1.0:
            idx = idx[torch.rand(n**3) < fraction]
        ijk = torch.stack([idx // (n * n), (idx // n) % n, idx % n], dim=1)
        coords = (ijk.float() + torch.rand(len(ijk), 3)) / n * 2.0 - 1.0
        return coords, idx

    def update(self, idx: Tensor, density: Tensor, decay: float = 0.95) -> None:
        """Fold fresh densities of the cells `idx` into the decayed running maximum."""
        flat = self.density.view(-1)
        flat[idx] = torch.maximum(flat[idx] * decay, density)
