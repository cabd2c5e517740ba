"""The fitting loop of Gaussian splatting models: optimiser set-up and the step loop ([1]_, 5).

`fit_static` optimises a `motion4d.fourd.Gaussians` set on posed images with Adam:
one parameter group per leaf, the learning rates of [1]_ (the position rate times the
scene extent, decayed exponentially to 1 % of its start; the higher-order SH
coefficients ``shN`` at ``lr_sh / 20`` in their own group, which is how the rate
ratio reaches Adam: scaling their gradients would be undone by Adam's normalisation),
the loss ``(1 - lambda) L1 + lambda (1 - SSIM)``, and the density control of
`motion4d.fourd.densify.DensifyStrategy`. `run_fit` is the same loop for any model
that can render a training view from a dict of leaves: dynamic models call it with
their own render function, extra parameter groups and regularisers.

References
----------
.. [1] B. Kerbl, G. Kopanas, T. Leimkuehler, G. Drettakis, "3D Gaussian Splatting
   for Real-Time Radiance Field Rendering", ACM Transactions on Graphics 42(4), 2023,
   sections 5 (optimisation) and 5.2 (adaptive control of Gaussians).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import Tensor

from motion4d.fourd.densify import DensifyStrategy
from motion4d.fourd.gaussians import Gaussians
from motion4d.fourd.losses import photometric_loss
from motion4d.fourd.projection import RasterConfig
from motion4d.fourd.raster import RenderOutput
from motion4d.types import Camera

__all__ = [
    "FitConfig",
    "FitResult",
    "Progress",
    "check_views",
    "fit_static",
    "gaussian_param_groups",
    "run_fit",
    "scene_extent",
]

#: ``callback(step, info)`` with ``info = {"loss": float, "psnr": float, "num": int}``.
Progress = Callable[[int, dict], None]


@dataclass(frozen=True)
class FitConfig:
    """Optimisation settings (the learning rates of [1]_ by default).

    Parameters
    ----------
    iters : int, default 2000
    lr_means : float, default 1.6e-4
        Initial position rate, times the scene extent; decays to `lr_means_final`.
    lr_means_final : float, default 1.6e-6
    lr_scales, lr_quats, lr_opacities, lr_sh0 : float
        0.005, 0.001, 0.05, 0.0025.
    lr_shN : float or None, default None
        Rate of the higher-order SH coefficients; None gives ``lr_sh0 / 20`` ([1]_).
    ssim_weight : float, default 0.2
        lambda of the loss ``(1 - lambda) L1 + lambda (1 - SSIM)``.
    background : tuple of float, default (0, 0, 0)
        Colour behind the Gaussians (white for D-NeRF scenes).
    raster : RasterConfig
    densify : DensifyStrategy or None
        None disables adaptive density control.
    seed : int, default 0
        Order of the training views and the split samples.
    batch : int, default 1
        Training views rendered per step; the photometric loss is their mean and the
        density statistics count each view (the authors' release of 4D Gaussian
        splatting, Yang et al. ICLR 2024, fits D-NeRF scenes with 2).
    """

    iters: int = 2000
    lr_means: float = 1.6e-4
    lr_means_final: float = 1.6e-6
    lr_scales: float = 0.005
    lr_quats: float = 0.001
    lr_opacities: float = 0.05
    lr_sh0: float = 0.0025
    lr_shN: float | None = None
    ssim_weight: float = 0.2
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    raster: RasterConfig = field(default_factory=RasterConfig)
    densify: DensifyStrategy | None = field(default_factory=DensifyStrategy)
    seed: int = 0
    batch: int = 1

    def __post_init__(self) -> None:
        if int(self.iters) != self.iters or self.iters < 1:
            raise ValueError(f"iters must be an integer >= 1; got {self.iters!r}")
        if int(self.batch) != self.batch or self.batch < 1:
            raise ValueError(f"batch must be an integer >= 1; got {self.batch!r}")
        bg = tuple(float(v) for v in self.background)
        if len(bg) != 3 or not all(math.isfinite(v) and 0 <= v <= 1 for v in bg):
            raise ValueError(f"background must be 3 values in [0, 1]; got {self.background!r}")
        object.__setattr__(self, "background", bg)


@dataclass
class FitResult:
    """Outcome of a fit: the model's Gaussians and the loss history."""

    gaussians: Gaussians
    losses: list[float]
    config: FitConfig

    def summary(self) -> dict:
        """Settings and final numbers as plain JSON-able values."""
        return {
            "iters": self.config.iters,
            "num_gaussians": len(self.gaussians),
            "final_loss": self.losses[-1] if self.losses else None,
            "config": asdict(self.config),
        }


def scene_extent(cameras: Sequence[Camera]) -> float:
    """1.1 times the largest camera distance from the cameras' mean centre ([1]_)."""
    centres = np.array([-(c.R.T @ c.t) for c in cameras])
    return float(1.1 * max(np.linalg.norm(centres - centres.mean(0), axis=1).max(), 1e-3))


def check_views(images: np.ndarray, cameras: Sequence[Camera]) -> np.ndarray:
    """Validate posed training images: (F, H, W, 3) in [0, 1], one camera of that size each."""
    imgs = np.asarray(images, dtype=np.float32)
    if imgs.ndim != 4 or imgs.shape[3] != 3:
        raise ValueError(f"images must have shape (F, H, W, 3); got {imgs.shape}")
    if len(cameras) != len(imgs):
        raise ValueError(
            f"cameras must have one camera per image ({len(imgs)}); got {len(cameras)}"
        )
    if not np.isfinite(imgs).all():
        raise ValueError("images contain NaN or infinite values")
    for i, cam in enumerate(cameras):
        if (cam.height, cam.width) != imgs.shape[1:3]:
            raise ValueError(
                f"camera {i} is {cam.width}x{cam.height}; images are "
                f"{imgs.shape[2]}x{imgs.shape[1]}"
            )
    return imgs


def gaussian_param_groups(params: dict[str, Tensor], cfg: FitConfig, extent: float) -> list[dict]:
    """Adam parameter groups of a Gaussian set, one per leaf, named after it."""
    lr_shn = cfg.lr_sh0 / 20.0 if cfg.lr_shN is None else cfg.lr_shN
    rates = {
        "means": cfg.lr_means * extent,
        "scales": cfg.lr_scales,
        "quats": cfg.lr_quats,
        "opacities": cfg.lr_opacities,
        "sh0": cfg.lr_sh0,
        "shN": lr_shn,
    }
    return [{"params": [params[k]], "lr": lr, "name": k} for k, lr in rates.items()]


def run_fit(
    params: dict[str, Tensor],
    groups: list[dict],
    num_views: int,
    render_view: Callable[[int], tuple[RenderOutput, Tensor]],
    cfg: FitConfig,
    *,
    extent: float,
    extra_loss: Callable[[int], Tensor | None] | None = None,
    callback: Progress | None = None,
    on_densify: Callable[[int], None] | None = None,
) -> list[float]:
    """The optimisation loop shared by the Gaussian models.

    Parameters
    ----------
    params : dict of Tensor
        The leaves density control acts on (``means``, ``scales``, ``quats``,
        ``opacities`` and any other per-Gaussian tensor); made leaves requiring grad.
    groups : list of dict
        Adam parameter groups; a group named ``"means"`` gets the exponential decay.
        Their ``params`` entries must be the tensors of `params` (or other leaves).
    num_views : int
        Training views, visited in a fresh random order every epoch, ``cfg.batch`` per
        step.
    render_view : callable
        ``render_view(i) -> (RenderOutput, target image (H, W, 3))`` reading `params`.
    cfg : FitConfig
    extent : float
        Scene extent (position rate, density control).
    extra_loss : callable, optional
        ``extra_loss(step)`` added to the photometric loss (regularisers).
    callback : callable, optional
        ``callback(step, {"loss", "psnr", "num"})`` after every step.
    on_densify : callable, optional
        ``on_densify(step)`` right after a step whose density control changed the set of
        Gaussians (`DensifyStrategy.step_post_backward` returned True), before the next
        render: rows may be replaced or reordered at an unchanged count, so a model that
        keeps per-Gaussian indices (an attachment to nodes, neighbour lists) rebuilds
        them here rather than by watching the count.

    Returns
    -------
    list of float
        The loss of every step.
    """
    opt = torch.optim.Adam(groups, eps=1e-15)
    strategy = cfg.densify
    state = strategy.initialize_state(params["means"].shape[0]) if strategy else {}
    gen = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    order: list[int] = []
    losses: list[float] = []
    decay = (cfg.lr_means_final / cfg.lr_means) ** (1.0 / max(cfg.iters - 1, 1))
    means_groups = [pg for pg in opt.param_groups if pg.get("name") == "means"]
    for step in range(cfg.iters):
        renders, loss = [], 0.0
        for _ in range(cfg.batch):
            if not order:
                order = list(gen.permutation(num_views))
            out, target = render_view(order.pop())
            if out.projected.means2d.requires_grad:
                out.projected.means2d.retain_grad()
            loss = (
                loss + photometric_loss(out.color, target, ssim_weight=cfg.ssim_weight) / cfg.batch
            )
            renders.append(out)
        if extra_loss is not None:
            reg = extra_loss(step)
            if reg is not None:
                loss = loss + reg
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        for pg in means_groups:
            pg["lr"] *= decay
        if strategy and strategy.step_post_backward(params, opt, state, renders, step, extent):
            if on_densify is not None:
                on_densify(step)
        losses.append(float(loss.detach()))
        if callback is not None:
            mse = float(torch.mean((out.color.detach().clamp(0, 1) - target) ** 2))
            psnr = 10 * math.log10(1.0 / max(mse, 1e-10))
            callback(step, {"loss": losses[-1], "psnr": psnr, "num": params["means"].shape[0]})
    return losses


def fit_static(
    images: np.ndarray,
    cameras: Sequence[Camera],
    gaussians: Gaussians,
    *,
    config: FitConfig | None = None,
    callback: Progress | None = None,
) -> FitResult:
    """Fit static 3D Gaussians to posed images ([1]_, section 5).

    Parameters
    ----------
    images : ndarray of shape (F, H, W, 3)
        Training images in [0, 1].
    cameras : sequence of Camera
        One per image, of size W x H.
    gaussians : Gaussians
        Initial Gaussians (modified in place and returned).
    config : FitConfig, optional
    callback : callable, optional
        ``callback(step, {"loss", "psnr", "num"})`` after every step (progress bars).

    Returns
    -------
    FitResult
    """
    cfg = config or FitConfig()
    imgs = check_views(images, cameras)
    targets = torch.from_numpy(imgs)
    extent = scene_extent(cameras)
    p = gaussians.params
    for k in p:
        p[k] = p[k].detach().clone().requires_grad_(True)
    bg = torch.tensor(cfg.background, dtype=torch.float32)

    def render_view(i: int) -> tuple[RenderOutput, Tensor]:
        return gaussians.render(cameras[i], background=bg, config=cfg.raster), targets[i]

    groups = gaussian_param_groups(p, cfg, extent)
    losses = run_fit(p, groups, len(imgs), render_view, cfg, extent=extent, callback=callback)
    for k in p:
        p[k] = p[k].detach()
    return FitResult(gaussians, losses, cfg)
