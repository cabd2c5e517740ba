"""The ``static`` model: one set of 3D Gaussians for all times ([1]_), the baseline.

`StaticModel.fit` starts from `motion4d.fourd.initialization.initial_points`, fits with
`motion4d.fourd.fitting.fit_static` on the scene's background colour under the schedule
of `static_fit_config` and renders every time the same. Every dynamic model must beat it.

References
----------
.. [1] B. Kerbl, G. Kopanas, T. Leimkuehler, G. Drettakis, "3D Gaussian Splatting
   for Real-Time Radiance Field Rendering", ACM Transactions on Graphics 42(4), 2023.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from torch import Tensor

from motion4d.fourd.densify import DensifyStrategy
from motion4d.fourd.fitting import FitConfig, Progress, fit_static
from motion4d.fourd.gaussians import Gaussians
from motion4d.fourd.initialization import initial_points
from motion4d.fourd.model import MODELS, Model4D
from motion4d.fourd.raster import RenderOutput
from motion4d.types import Camera

__all__ = ["StaticModel", "static_fit_config"]


def static_fit_config(
    iters: int,
    *,
    background: tuple[float, float, float] = (0.0, 0.0, 0.0),
    seed: int = 0,
    max_gaussians: int = 200_000,
    **densify: Any,
) -> FitConfig:
    """The fitting schedule for a budget of `iters` steps.

    [1]_ densifies from step 500 to 15000 of 30000 (every 100) and resets opacities every
    3000; scaled to `iters`, densification runs from ``min(100, stop)`` to
    ``stop = 0.6 iters`` so the last 40 % refine a fixed set, and the opacity reset
    interval is a fifth of `stop` (`DensifyStrategy.reset_interval`).
    `densify` overrides `DensifyStrategy` fields.
    """
    stop = int(0.6 * iters)
    opts = {"start": min(100, stop), "stop": stop, "every": 100, "max_gaussians": max_gaussians}
    opts.update(densify)
    return FitConfig(iters=iters, seed=seed, background=background, densify=DensifyStrategy(**opts))


class StaticModel(Model4D):
    """Static 3D Gaussian Splatting: the same Gaussians at every time.

    Parameters
    ----------
    gaussians : Gaussians
    meta : dict, optional
        See `Model4D.meta`.
    """

    model_type = "static"
    time_varying = False

    def __init__(self, gaussians: Gaussians, meta: dict | None = None) -> None:
        self.gaussians = gaussians
        self.meta = dict(meta or {})

    @classmethod
    def fit(
        cls,
        scene,
        *,
        iters: int = 2000,
        seed: int = 0,
        callback: Progress | None = None,
        init: str = "auto",
        num_init: int = 20000,
        config: FitConfig | None = None,
        **densify: Any,
    ) -> StaticModel:
        """Fit to a `motion4d.fourd.data.SceneData` (all its images, whatever their time).

        Parameters
        ----------
        scene : SceneData
        iters : int, default 2000
        seed : int, default 0
        callback : callable, optional
            ``callback(step, {"loss", "psnr", "num"})``.
        init : str, default "auto"
            See `motion4d.fourd.initialization.initial_points`.
        num_init : int, default 20000
        config : FitConfig, optional
            Replaces `static_fit_config` (then `iters` and `densify` are ignored).
        **densify
            `DensifyStrategy` fields for `static_fit_config`.
        """
        # one set for all times: views of any time may be matched with each other
        flat = replace(scene, times=np.zeros(len(scene.times)))
        start = initial_points(flat, method=init, num=num_init, rng=seed)
        g = Gaussians.from_points(start.points, start.colors, rng=seed)
        cfg = config or static_fit_config(iters, background=scene.background, seed=seed, **densify)
        res = fit_static(scene.images, scene.cameras, g, config=cfg, callback=callback)
        meta = {
            **scene.fit_meta(cfg.iters, background=cfg.background),
            "init": start.source,
            "num_init": len(start.points),
            "final_loss": res.losses[-1],
        }
        return cls(res.gaussians, meta)

    def render(
        self, camera: Camera, t: float = 0.0, *, background: Tensor | None = None
    ) -> RenderOutput:
        """Render `camera` (the same at every time `t` in [0, 1])."""
        self.check_time(t)
        bg = self.background_tensor() if background is None else background
        return self.gaussians.render(camera, background=bg)

    def gaussians_at(self, t: float) -> Gaussians:
        """The Gaussians (the same at every time)."""
        self.check_time(t)
        return self.gaussians.detach()

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The Gaussians in gsplat's layout."""
        return self.gaussians.arrays()

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> StaticModel:
        """Rebuild from `to_arrays`."""
        return cls(Gaussians.from_arrays(arrays), meta)


MODELS.register(
    "static", StaticModel, summary="static 3D Gaussian Splatting (one set for all times)"
)
