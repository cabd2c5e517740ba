"""Factorised space-time feature planes (K-planes / HexPlane) and their small decoder.

A point ``(x, y, z, t)`` (space already contracted to ``[-1, 1]^3``, time mapped to
``[-1, 1]``) reads bilinearly interpolated features from the planes of the coordinate
pairs ``xy, xz, yz`` (space) and ``xt, yt, zt`` (space-time); the features of the
planes are multiplied element-wise (the Hadamard product of K-planes [1]_, which lets
a plane switch a feature off) and the products of several resolutions are
concatenated. The time planes start at 1, so a fresh field is static and time
dependence is learnt only where the images need it ([1]_, section 3.1). A tiny MLP
decodes the feature into a density and a colour, plus any extra outputs (scene flow
and disocclusion weights for `motion4d.fields.nsff`).

Regularisers of [1]_ (section 3.2): `plane_tv` (total variation of the space planes
and the space axis of the space-time planes) and `time_smoothness` (squared second
difference along time of the space-time planes).

References
----------
.. [1] S. Fridovich-Keil, G. Meanti, F. Warburg, B. Recht, A. Kanazawa, "K-Planes:
   Explicit Radiance Fields in Space, Time, and Appearance", CVPR 2023.
.. [2] A. Cao, J. Johnson, "HexPlane: A Fast Representation for Dynamic Scenes",
   CVPR 2023.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["FeaturePlanes", "PlaneField", "plane_tv", "time_smoothness"]

#: Coordinate pairs of the planes: 0, 1, 2 are x, y, z and 3 is t.
SPACE_PAIRS = ((0, 1), (0, 2), (1, 2))
TIME_PAIRS = ((0, 3), (1, 3), (2, 3))


class FeaturePlanes(nn.Module):
    """Multi-resolution feature planes over (x, y, z) or (x, y, z, t).

    Parameters
    ----------
    resolutions : sequence of int
        Spatial plane resolutions (one set of planes per entry).
    features : int
        Feature channels per plane.
    time_resolution : int, optional
        Samples along t of the space-time planes; None for a static (3-plane) field.
    seed : int
    """

    def __init__(
        self,
        resolutions: Sequence[int],
        features: int,
        time_resolution: int | None = None,
        *,
        seed: int = 0,
    ) -> None:
        super().__init__()
        gen = torch.Generator().manual_seed(seed)
        self.resolutions = tuple(int(r) for r in resolutions)
        self.features = int(features)
        self.dynamic = time_resolution is not None
        self.pairs = SPACE_PAIRS + (TIME_PAIRS if self.dynamic else ())
        planes = []
        for res in self.resolutions:
            for _, b in self.pairs:
                rb = int(time_resolution) if b == 3 else res
                if b == 3:  # time planes start at 1: the field starts static
                    p = torch.ones(1, self.features, rb, res)
                else:
                    p = 0.1 + 0.4 * torch.rand(1, self.features, rb, res, generator=gen)
                planes.append(nn.Parameter(p))
        self.planes = nn.ParameterList(planes)

    @property
    def out_features(self) -> int:
        """Length of the feature vector `forward` returns."""
        return self.features * len(self.resolutions)

    def forward(self, coords: Tensor) -> Tensor:
        """Features (N, out_features) at `coords` (N, 3 or 4) in [-1, 1]."""
        out = []
        k = 0
        for _ in self.resolutions:
            prod = None
            for a, b in self.pairs:
                # grid_sample: x indexes the width (first coordinate), y the height
                grid = coords[:, [a, b]].view(1, -1, 1, 2)
                f = F.grid_sample(
                    self.planes[k], grid, mode="bilinear", padding_mode="border", align_corners=True
                )[0, :, :, 0].t()
                prod = f if prod is None else prod * f
                k += 1
            out.append(prod)
        return torch.cat(out, dim=1)

    def space_planes(self) -> list[Tensor]:
        """The (x, y, z)-only planes."""
        n = len(self.pairs)
        return [self.planes[i] for i in range(len(self.planes)) if i % n < 3]

    def time_planes(self) -> list[Tensor]:
        """The space-time planes (time along the height axis)."""
        n = len(self.pairs)
        return [self.planes[i] for i in range(len(self.planes)) if i % n >= 3]


class PlaneField(nn.Module):
    """Feature planes plus a one-hidden-layer MLP: density, colour and `extra` outputs.

    Parameters
    ----------
    resolutions, features, time_resolution, seed
        See `FeaturePlanes`.
    hidden : int
        Hidden units of the decoder.
    extra : int
        Further raw outputs (returned unactivated).
    density_bias : float
        Added to the raw density before the softplus (negative: starts near empty).
    """

    def __init__(
        self,
        resolutions: Sequence[int],
        features: int,
        time_resolution: int | None = None,
        *,
        hidden: int = 64,
        extra: int = 0,
        density_bias: float = -1.0,
        seed: int = 0,
    ) -> None:
        super().__init__()
        torch.manual_seed(seed)
        self.grid = FeaturePlanes(resolutions, features, time_resolution, seed=seed)
        self.mlp = nn.Sequential(
            nn.Linear(self.grid.out_features, hidden),
            nn.ReLU(),
            nn.Linear(hidden, 4 + extra),
        )
        self.extra = int(extra)
        self.density_bias = float(density_bias)

    def forward(self, coords: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``(density (N,), rgb (N, 3), extra (N, extra))`` at `coords` (N, 3 or 4)."""
        h = self.mlp(self.grid(coords))
        sigma = F.softplus(h[:, 0] + self.density_bias) * 10.0
        rgb = torch.sigmoid(h[:, 1:4])
        return sigma, rgb, h[:, 4:]


def plane_tv(planes: Sequence[Tensor], *, space_only_rows: bool = False) -> Tensor:
    """Total variation of feature planes: mean squared neighbour difference ([1]_ eq. 4).

    `space_only_rows` skips the difference along the height (time) axis, for the
    space-time planes whose time axis `time_smoothness` regularises instead.
    """
    total = planes[0].new_zeros(())
    for p in planes:
        total = total + ((p[..., :, 1:] - p[..., :, :-1]) ** 2).mean()
        if not space_only_rows and p.shape[-2] > 1:
            total = total + ((p[..., 1:, :] - p[..., :-1, :]) ** 2).mean()
    return total / max(len(planes), 1)


def time_smoothness(planes: Sequence[Tensor]) -> Tensor:
    """Squared second difference along the time axis of space-time planes ([1]_ eq. 5)."""
    total = planes[0].new_zeros(()) if planes else torch.zeros(())
    n = 0
    for p in planes:
        if p.shape[-2] >= 3:
            d2 = p[..., 2:, :] - 2 * p[..., 1:-1, :] + p[..., :-2, :]
            total = total + (d2**2).mean()
            n += 1
    return total / max(n, 1)
