"""The 3D Gaussian container: raw parameters in gsplat's layout, activations, start values.

`Gaussians` holds the parameters of a set of 3D Gaussians as torch leaves under the
names and pre-activation conventions of gsplat's ``splats`` dict ([2]_), which is also
the standard 3DGS PLY layout ([1]_): ``means`` (N, 3), ``scales`` (N, 3) log-scales,
``quats`` (N, 4) unnormalised (w, x, y, z), ``opacities`` (N,) logits, ``sh0`` (N, 1, 3)
the DC coefficient and ``shN`` (N, B - 1, 3) the higher-order SH coefficients. Keeping
``sh0`` and ``shN`` as separate leaves is what lets the optimiser give ``shN`` its own
learning rate (``lr / 20`` in [1]_). The activations are properties (`scales` is
``exp``, `opacities` is ``sigmoid`` of the raw values); the raw values are in `params`.

Dynamic models reuse the container for their canonical / per-time Gaussians; fitting
lives in `motion4d.fourd.fitting`, density control in `motion4d.fourd.densify` and
`motion4d.fourd.densify_ops`, model files in `motion4d.fourd.model_io`.

References
----------
.. [1] B. Kerbl, G. Kopanas, T. Leimkuehler, G. Drettakis, "3D Gaussian Splatting
   for Real-Time Radiance Field Rendering", ACM Transactions on Graphics 42(4), 2023.
.. [2] V. Ye et al., "gsplat: An Open-Source Library for Gaussian Splatting",
   arXiv:2409.06765, 2024 (the parameter layout).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from motion4d.fourd.projection import RasterConfig, eval_sh, num_sh_bases
from motion4d.fourd.raster import RenderOutput, rasterize
from motion4d.types import Camera

__all__ = ["PARAM_NAMES", "SH_C0", "Gaussians", "logit", "rgb_to_sh0"]

#: Parameter names, in gsplat's layout.
PARAM_NAMES = ("means", "scales", "quats", "opacities", "sh0", "shN")
#: The degree-0 SH basis constant: colour = ``SH_C0 * sh0 + 0.5``.
SH_C0 = 0.28209479177387814


def logit(p: Tensor | float) -> Tensor:
    """Inverse sigmoid ``log(p / (1 - p))`` (float32)."""
    p = torch.as_tensor(p, dtype=torch.float32)
    return torch.log(p / (1 - p))


def rgb_to_sh0(rgb: np.ndarray) -> np.ndarray:
    """DC SH coefficient of a colour in [0, 1], shape (..., 3)."""
    return (np.clip(rgb, 0.0, 1.0) - 0.5) / SH_C0


def _f32(a: object) -> Tensor:
    return torch.tensor(np.asarray(a), dtype=torch.float32)


class Gaussians:
    """A set of 3D Gaussians with raw (pre-activation) parameters in gsplat's layout.

    Parameters
    ----------
    means : Tensor of shape (N, 3)
    scales : Tensor of shape (N, 3)
        Log-scales.
    quats : Tensor of shape (N, 4)
        (w, x, y, z), normalised when used.
    opacities : Tensor of shape (N,)
        Opacity logits.
    sh0 : Tensor of shape (N, 1, 3)
        DC SH coefficient; colour is ``SH + 0.5``.
    shN : Tensor of shape (N, B - 1, 3), optional
        Higher-order SH coefficients, ``B = (degree + 1)^2``; none (degree 0) by default.
    """

    def __init__(
        self,
        means: Tensor,
        scales: Tensor,
        quats: Tensor,
        opacities: Tensor,
        sh0: Tensor,
        shN: Tensor | None = None,
    ) -> None:
        n = means.shape[0]
        if shN is None:
            shN = torch.zeros((n, 0, 3), dtype=sh0.dtype)
        for name, t, shape in (
            ("means", means, (n, 3)),
            ("scales", scales, (n, 3)),
            ("quats", quats, (n, 4)),
            ("opacities", opacities, (n,)),
            ("sh0", sh0, (n, 1, 3)),
        ):
            if tuple(t.shape) != shape:
                raise ValueError(f"{name} must have shape {shape}; got {tuple(t.shape)}")
        if (
            shN.ndim != 3
            or shN.shape[0] != n
            or shN.shape[2] != 3
            or shN.shape[1] not in (0, 3, 8, 15)
        ):
            raise ValueError(
                f"shN must have shape ({n}, B - 1, 3), B in 1, 4, 9, 16; got {tuple(shN.shape)}"
            )
        self.params: dict[str, Tensor] = {
            "means": means,
            "scales": scales,
            "quats": quats,
            "opacities": opacities,
            "sh0": sh0,
            "shN": shN,
        }

    def __len__(self) -> int:
        return int(self.params["means"].shape[0])

    @property
    def sh_degree(self) -> int:
        """Degree of the SH colour model."""
        return round(math.sqrt(self.params["shN"].shape[1] + 1)) - 1

    @property
    def scales(self) -> Tensor:
        """Activated scales ``exp(params['scales'])``, shape (N, 3)."""
        return torch.exp(self.params["scales"])

    @property
    def opacities(self) -> Tensor:
        """Activated opacities ``sigmoid(params['opacities'])``, shape (N,)."""
        return torch.sigmoid(self.params["opacities"])

    @property
    def sh(self) -> Tensor:
        """All SH coefficients ``cat(sh0, shN)``, shape (N, B, 3)."""
        return torch.cat([self.params["sh0"], self.params["shN"]], dim=1)

    def detach(self) -> Gaussians:
        """The same values as plain (non-leaf, no-grad) tensors, in a new container."""
        return Gaussians(*(self.params[k].detach() for k in PARAM_NAMES))

    @classmethod
    def from_points(
        cls,
        points: np.ndarray,
        colors: np.ndarray | None = None,
        *,
        sh_degree: int = 0,
        opacity: float = 0.1,
        rng: int | np.random.Generator | None = None,
    ) -> Gaussians:
        """Initialise one isotropic Gaussian per point, as [1]_ does from SfM points.

        Parameters
        ----------
        points : ndarray of shape (N, 3)
        colors : ndarray of shape (N, 3), optional
            RGB in [0, 1]; random when absent.
        sh_degree : int, default 0
        opacity : float, default 0.1
        rng : int, Generator or None
            For the random colours.

        Returns
        -------
        Gaussians
            Scales are the mean distance to the three nearest neighbours.
        """
        from scipy.spatial import cKDTree

        from motion4d._validate import check_points

        pts = check_points(points, "points", dim=3)
        if len(pts) < 2:
            raise ValueError(f"points must hold at least 2 points; got {len(pts)}")
        gen = np.random.default_rng(rng)
        col = gen.uniform(0, 1, (len(pts), 3)) if colors is None else np.asarray(colors, float)
        if col.shape != pts.shape:
            raise ValueError(f"colors must have shape {pts.shape}; got {col.shape}")
        if not 0 < opacity < 1:
            raise ValueError(f"opacity must be in (0, 1); got {opacity}")
        if sh_degree not in (0, 1, 2, 3):
            raise ValueError(f"sh_degree must be 0, 1, 2 or 3; got {sh_degree}")
        k = min(4, len(pts))
        dist, _ = cKDTree(pts).query(pts, k=k)
        scale = np.maximum(dist[:, 1:].mean(axis=1), 1e-7)
        n = len(pts)
        return cls(
            _f32(pts),
            _f32(np.log(scale)[:, None].repeat(3, 1)),
            _f32(np.tile([1.0, 0, 0, 0], (n, 1))),
            logit(opacity).expand(n).clone(),
            _f32(rgb_to_sh0(col)[:, None]),
            torch.zeros((n, num_sh_bases(sh_degree) - 1, 3)),
        )

    @classmethod
    def random(
        cls,
        bounds: tuple[Sequence[float], Sequence[float]],
        num: int,
        *,
        sh_degree: int = 0,
        opacity: float = 0.1,
        rng: int | np.random.Generator | None = None,
    ) -> Gaussians:
        """`num` Gaussians uniform in the box ``bounds = (lower, upper)``.

        For tests; scenes start from `motion4d.fourd.initialization.initial_points`.
        """
        lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in bounds)
        if not (hi > lo).all():
            raise ValueError(f"bounds must have upper > lower; got {lo}, {hi}")
        if int(num) < 2:
            raise ValueError(f"num must be >= 2; got {num}")
        gen = np.random.default_rng(rng)
        pts = gen.uniform(lo, hi, (int(num), 3))
        return cls.from_points(pts, sh_degree=sh_degree, opacity=opacity, rng=gen)

    def render(
        self,
        camera: Camera,
        *,
        background: Tensor | None = None,
        config: RasterConfig | None = None,
        backend: str = "fast",
    ) -> RenderOutput:
        """Render into `camera` (see `motion4d.fourd.rasterize`)."""
        p = self.params
        viewmat = torch.eye(4, dtype=p["means"].dtype)
        viewmat[:3, :3] = torch.as_tensor(camera.R, dtype=viewmat.dtype)
        viewmat[:3, 3] = torch.as_tensor(camera.t, dtype=viewmat.dtype)
        K = torch.as_tensor(camera.K, dtype=viewmat.dtype)
        dirs = None
        if p["shN"].shape[1] > 0:
            centre = torch.as_tensor(-(camera.R.T @ camera.t), dtype=viewmat.dtype)
            dirs = p["means"] - centre
            dirs = dirs / torch.linalg.vector_norm(dirs, dim=-1, keepdim=True).clamp_min(1e-12)
        colors = eval_sh(self.sh, dirs)
        return rasterize(
            p["means"],
            p["quats"],
            self.scales,
            self.opacities,
            colors,
            viewmat,
            K,
            camera.width,
            camera.height,
            background=background,
            config=config,
            backend=backend,
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """The raw parameters as float32 numpy arrays, keyed by `PARAM_NAMES`."""
        return {k: self.params[k].detach().cpu().numpy().astype(np.float32) for k in PARAM_NAMES}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], prefix: str = "") -> Gaussians:
        """Build from `arrays` (as written by `arrays`, keys optionally prefixed).

        Raises
        ------
        ValueError
            If a parameter is missing, has the wrong shape or holds NaN / inf.
        """
        missing = [k for k in PARAM_NAMES if prefix + k not in arrays]
        if missing:
            raise ValueError(f"model is missing {', '.join(prefix + k for k in missing)}")
        vals = {}
        for k in PARAM_NAMES:
            a = np.asarray(arrays[prefix + k])
            if a.dtype.kind not in "fiu" or not np.isfinite(a).all():
                raise ValueError(f"model parameter {prefix + k!r} holds NaN, inf or non-numbers")
            vals[k] = _f32(a)
        return cls(*(vals[k] for k in PARAM_NAMES))

    def to_ply(self):
        """The parameters in the standard 3DGS PLY layout (`motion4d.io.ply.GaussianPly`)."""
        from motion4d.io.ply import GaussianPly

        p = self.arrays()
        return GaussianPly(
            p["means"], p["sh0"][:, 0], p["shN"], p["opacities"], p["scales"], p["quats"]
        )

    @classmethod
    def from_ply(cls, ply) -> Gaussians:
        """Build from a `motion4d.io.ply.GaussianPly`."""
        return cls(
            _f32(ply.means),
            _f32(ply.log_scales),
            _f32(ply.quats),
            _f32(ply.opacity_logits),
            _f32(ply.sh_dc[:, None]),
            _f32(ply.sh_rest),
        )
