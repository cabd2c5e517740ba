"""The ``gauss4d`` model: 4D Gaussians with temporal slicing (Yang et al. [1]_, [2]_).

Each primitive is a Gaussian in space-time (math in `motion4d.fourd.gauss4d_math`):
mean (x, y, z, t), log-scales (4,), a 4D rotation from a left and a right quaternion,
an opacity and SH colour coefficients (3D SH, time-invariant: the 4D spherindrical
harmonics of [1]_ are not used). Rendering at time t slices every Gaussian at t and
splats the conditional 3D Gaussians with their opacity times the temporal marginal;
Gaussians whose sliced opacity is below the rasterizer's alpha threshold are skipped
(marked invisible), so a time sees only the primitives alive then. Works from one view
per time (monocular video) as well as from several.

Fitting (`Gauss4D.fit`): two (view, time) images per step, photometric loss plus the
4D consistency loss and the opacity entropy loss of 4D-Rotor [2]_, and the time-aware
density control of `SpaceTimeDensify`.

References
----------
.. [1] Z. Yang, H. Yang, Z. Pan, L. Zhang, "Real-time Photorealistic Dynamic Scene
   Representation and Rendering with 4D Gaussian Splatting", ICLR 2024.
.. [2] Y. Duan, F. Wei, Q. Dai, Y. He, W. Chen, B. Chen, "4D-Rotor Gaussian Splatting:
   Towards Efficient Novel View Synthesis for Dynamic Scenes", SIGGRAPH 2024.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from motion4d.fourd import densify_ops
from motion4d.fourd.densify import DensifyStrategy, step_renders
from motion4d.fourd.fitting import FitConfig, Progress, run_fit, scene_extent
from motion4d.fourd.gauss4d_math import (
    consistency_loss,
    covariance_4d,
    opacity_entropy_loss,
    rotation_4d,
    slice_gaussians,
)
from motion4d.fourd.gaussians import Gaussians, logit, rgb_to_sh0
from motion4d.fourd.initialization import initial_points, sequence_points
from motion4d.fourd.model import MODELS, Model4D
from motion4d.fourd.projection import RasterConfig, eval_sh, project_covariances
from motion4d.fourd.raster import RenderOutput, render_projected
from motion4d.types import Camera

__all__ = ["PARAMS_4D", "Gauss4D", "SpaceTimeDensify"]

#: Parameter names of a 4D Gaussian set.
PARAMS_4D = ("means", "scales", "quats_left", "quats_right", "opacities", "sh0", "shN")


def _view(camera: Camera) -> tuple[Tensor, Tensor]:
    viewmat = torch.eye(4)
    viewmat[:3, :3] = torch.as_tensor(camera.R, dtype=torch.float32)
    viewmat[:3, 3] = torch.as_tensor(camera.t, dtype=torch.float32)
    return viewmat, torch.as_tensor(camera.K, dtype=torch.float32)


def render_4d(
    params: dict[str, Tensor],
    camera: Camera,
    t: float,
    *,
    background: Tensor | None = None,
    config: RasterConfig | None = None,
) -> RenderOutput:
    """Render 4D Gaussians (raw parameters `PARAMS_4D`) into `camera` at time `t`."""
    cfg = config or RasterConfig()
    cov = covariance_4d(params["quats_left"], params["quats_right"], torch.exp(params["scales"]))
    sl = slice_gaussians(params["means"], cov, t)
    opac = torch.sigmoid(params["opacities"]) * sl.weights
    viewmat, K = _view(camera)
    proj = project_covariances(
        sl.means, sl.covariances, viewmat, K, camera.width, camera.height, config=cfg
    )
    proj = proj._replace(visible=proj.visible & (opac.detach() >= cfg.alpha_min))
    sh = torch.cat([params["sh0"], params["shN"]], dim=1)
    dirs = None
    if params["shN"].shape[1] > 0:
        centre = torch.as_tensor(-(camera.R.T @ camera.t), dtype=torch.float32)
        dirs = sl.means - centre
        dirs = dirs / torch.linalg.vector_norm(dirs, dim=-1, keepdim=True).clamp_min(1e-12)
    return render_projected(
        proj,
        opac,
        eval_sh(sh, dirs),
        camera.width,
        camera.height,
        background=background,
        config=cfg,
    )


@dataclass(frozen=True)
class SpaceTimeDensify(DensifyStrategy):
    """Time-aware adaptive density control of 4D Gaussians ([1]_, section 3.4).

    The policy of `DensifyStrategy` (same schedule, gradient statistics and thresholds),
    with space-time in place of space: the view-space gradient is averaged over the
    renders in which a Gaussian is alive (its sliced opacity reaches the alpha
    threshold), a Gaussian is "large" when its spatial extent exceeds `percent_dense` of
    the scene or its temporal extent exceeds `percent_dense_time` of the time span, and
    a split draws both children from the full 4D Gaussian, so long-lived primitives
    that need refining divide in time as well as in space.

    Parameters
    ----------
    percent_dense_time : float, default 0.25
        Temporal standard deviation (in units of the [0, 1] time span) above which a
        Gaussian with a large gradient splits.
    """

    percent_dense_time: float = 0.25
    prune_scale3d: float | None = None
    prune_scale2d: float | None = None

    def select(self, params, state, extent, step):
        """Masks of the Gaussians to clone and to split (space-time extent)."""
        n = params["means"].shape[0]
        avg = state["grad"] / state["count"].clamp_min(1)
        s = torch.exp(params["scales"].detach())
        big = (s[:, :3].max(dim=1).values > self.percent_dense * extent) | (
            s[:, 3] > self.percent_dense_time
        )
        want = avg >= self.grad_threshold
        if n >= self.max_gaussians:
            want[:] = False
        return want & ~big, want & big

    def step_post_backward(self, params, optimizer, state, out, step, scene_extent):
        """Accumulate statistics; on schedule prune, clone and split in space-time.

        Returns True when the set changed (as `DensifyStrategy.step_post_backward`).
        """
        renders = step_renders(out)
        for o in renders:
            if step < self.stop and o.projected.means2d.grad is not None:
                self.accumulate_gradients(state, o, len(renders))
        changed = self.refine(
            params,
            optimizer,
            state,
            scene_extent,
            step,
            rotation=_rotations_4d,
            extra_means="times" if "times" in params else None,
        )
        if self.resets_at(step):
            densify_ops.reset_opacity(params, optimizer, 0.01)
        return changed


def _rotations_4d(params: dict[str, Tensor], idx: Tensor) -> Tensor:
    """The 4D rotations of Gaussians `idx` (for `densify_ops.grow`'s split samples)."""
    return rotation_4d(params["quats_left"].detach()[idx], params["quats_right"].detach()[idx])


class Gauss4D(Model4D):
    """4D Gaussian splatting with temporal slicing ([1]_, [2]_).

    Parameters
    ----------
    params : dict of Tensor
        Raw parameters `PARAMS_4D`: ``means`` (N, 4), ``scales`` (N, 4) log,
        ``quats_left`` / ``quats_right`` (N, 4), ``opacities`` (N,) logits, ``sh0``
        (N, 1, 3), ``shN`` (N, B - 1, 3).
    meta : dict, optional
        See `Model4D.meta`.
    """

    model_type = "gauss4d"
    min_times = 2

    def __init__(self, params: dict[str, Tensor], meta: dict | None = None) -> None:
        missing = [k for k in PARAMS_4D if k not in params]
        if missing:
            raise ValueError(f"gauss4d model is missing {', '.join(missing)}")
        n = params["means"].shape[0]
        for k, shape in (
            ("means", (n, 4)),
            ("scales", (n, 4)),
            ("quats_left", (n, 4)),
            ("quats_right", (n, 4)),
            ("opacities", (n,)),
            ("sh0", (n, 1, 3)),
        ):
            if tuple(params[k].shape) != shape:
                raise ValueError(f"{k} must have shape {shape}; got {tuple(params[k].shape)}")
        self.params = {k: params[k] for k in PARAMS_4D}
        self.meta = dict(meta or {})

    def __len__(self) -> int:
        return int(self.params["means"].shape[0])

    @classmethod
    def from_points(
        cls,
        points: np.ndarray,
        times: np.ndarray,
        colors: np.ndarray,
        *,
        time_scale: float,
        opacity: float = 0.1,
        meta: dict | None = None,
    ) -> Gauss4D:
        """One axis-aligned 4D Gaussian per point (spatial scale: 3-NN mean distance)."""
        g = Gaussians.from_points(points, colors, opacity=opacity)
        n = len(g)
        t = torch.as_tensor(np.asarray(times, dtype=np.float32)).reshape(n, 1)
        unit = torch.tensor([1.0, 0, 0, 0]).repeat(n, 1)
        params = {
            "means": torch.cat([g.params["means"], t], dim=1),
            "scales": torch.cat(
                [g.params["scales"], torch.full((n, 1), float(np.log(time_scale)))], dim=1
            ),
            "quats_left": unit.clone(),
            "quats_right": unit.clone(),
            "opacities": logit(opacity).expand(n).clone(),
            "sh0": torch.as_tensor(rgb_to_sh0(np.asarray(colors))[:, None], dtype=torch.float32),
            "shN": torch.zeros((n, 0, 3)),
        }
        return cls(params, meta)

    @classmethod
    def _from_sequence_points(cls, scene, times: np.ndarray, seed: int) -> Gauss4D:
        """Start from points of the whole sequence (not tied to a time).

        Each point gets a temporal mean drawn uniformly over the training times and a
        temporal variance of a fifth of their span (the initial temporal scale of the
        authors' release of [1]_), so the start renders as the static scene at every
        time and the fit narrows the Gaussians in time where the scene moves.
        """
        gen = np.random.default_rng(seed)
        ts = gen.uniform(times[0], times[-1], len(scene.points))
        return cls.from_points(scene.points, ts, scene.colors, time_scale=_release_scale(times))

    def slice_at(self, t: float):
        """`motion4d.fourd.gauss4d_math.Slice4D` of the Gaussians at time `t`."""
        p = self.params
        cov = covariance_4d(p["quats_left"], p["quats_right"], torch.exp(p["scales"]))
        return slice_gaussians(p["means"], cov, self.check_time(t))

    def render(
        self, camera: Camera, t: float = 0.0, *, background: Tensor | None = None
    ) -> RenderOutput:
        """Render `camera` at time `t` in [0, 1]."""
        bg = self.background_tensor() if background is None else background
        return render_4d(self.params, camera, self.check_time(t), background=bg)

    def gaussians_at(self, t: float) -> Gaussians:
        """The sliced 3D Gaussians at `t` (opacity times the temporal marginal).

        The sliced covariance is written as rotation and scales by its eigenvectors.
        """
        with torch.no_grad():
            sl = self.slice_at(t)
            evals, evecs = torch.linalg.eigh(sl.covariances.double())
            evecs = evecs * torch.sign(torch.linalg.det(evecs))[:, None, None]
            from motion4d.geometry.rotations import matrix_to_quat

            quats = torch.from_numpy(matrix_to_quat(evecs.numpy())).float()
            scales = 0.5 * torch.log(evals.clamp_min(1e-20)).float()
            opac = (torch.sigmoid(self.params["opacities"]) * sl.weights).clamp(1e-6, 1 - 1e-6)
            return Gaussians(
                sl.means.detach(),
                scales,
                quats,
                logit(opac),
                self.params["sh0"].detach(),
                self.params["shN"].detach(),
            )

    def means_at(self, t: float) -> np.ndarray:
        """Sliced means at `t`, shape (N, 3): ``mu_x + Sigma_xt / Sigma_tt (t - mu_t)``."""
        with torch.no_grad():
            return self.slice_at(t).means.numpy().astype(np.float32)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The raw parameters `PARAMS_4D` as float32 arrays."""
        return {k: v.detach().numpy().astype(np.float32) for k, v in self.params.items()}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> Gauss4D:
        """Rebuild from `to_arrays` (ValueError when parameters are missing or bad)."""
        missing = [k for k in PARAMS_4D if k not in arrays]
        if missing:
            raise ValueError(f"gauss4d model is missing {', '.join(missing)}")
        return cls(
            {k: torch.tensor(np.asarray(arrays[k]), dtype=torch.float32) for k in PARAMS_4D}, meta
        )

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
        consistency_weight: float = 0.01,
        entropy_weight: float = 0.001,
        neighbours: int = 8,
        max_gaussians: int = 200_000,
        lr_time: float = 1e-3,
        lr_rotation: float = 5e-3,
        time_scale: float | None = None,
        batch: int = 2,
    ) -> Gauss4D:
        """Fit to a `motion4d.fourd.data.SceneData` (one or more views per time).

        Parameters
        ----------
        scene : SceneData
        iters : int, default 2000
        seed : int, default 0
        callback : callable, optional
            ``callback(step, {"loss", "psnr", "num"})``.
        init : str, default "auto"
            Start points per training time (`motion4d.fourd.initialization.initial_points`
            on that time's images), each at its time with the temporal scale
            `time_scale`. With one camera per time and no points or depth, the points of
            the whole sequence instead (`motion4d.fourd.initialization.sequence_points`),
            at uniform random times with a temporal variance of a fifth of the time span.
        num_init : int, default 20000
            Start points over all times.
        consistency_weight, entropy_weight : float, default 0.01, 0.001
            Weights of the 4D consistency and opacity entropy losses ([2]_).
        neighbours : int, default 8
            Space-time neighbours of the consistency loss (recomputed after each
            densification).
        max_gaussians : int, default 200000
        lr_time : float, default 1e-3
            Adam rate of the temporal means, constant (the authors' release of [1]_
            does not decay it either); a parameter group of its own, as a rate must be
            for Adam (scaling the time column's gradient, as before, was undone by
            Adam's normalisation and left the times at the decaying position rate).
        lr_rotation : float, default 5e-3
            Adam rate of the two quaternions (five times the 3D rate of [1]_: with a
            few hundred steps, not 30000, the space-time tilt that carries the motion
            must be reachable).
        time_scale : float, optional
            Initial temporal standard deviation of the per-time start, in units of the
            smallest time step. None (the default): the initial temporal scale of the
            authors' release of [1]_, a variance of a fifth of the time span, so every
            start point covers most of the sequence and static parts need no copy per
            time (a start one time step wide left each time ~1/T of the Gaussians:
            25.66 vs 28.73 dB held-out on the synthetic rigid scene, 13 times,
            ``benchmarks/RESULTS.md``).
        batch : int, default 2
            Training images per step, their mean loss (`motion4d.fourd.fitting.FitConfig
            .batch`; the authors' release of [1]_ fits D-NeRF scenes with 2). On the
            synthetic rigid scene (13 times, 8 views, 900 steps) 28.88 -> 33.35 dB held
            out for about twice the CPU time, where 1800 steps of one image stay at
            28.72 dB: not the number of renders (``benchmarks/RESULTS.md``).
        """
        times = scene.unique_times
        cls.check_scene(scene)
        step_t = float(np.min(np.diff(times)))
        scene, seq_source = sequence_points(scene, method=init, num=num_init, rng=seed)
        if seq_source is not None:
            model = cls._from_sequence_points(scene, times, seed)
            sources = {seq_source}
        else:
            pts, cols, ts, sources = [], [], [], set()
            per = max(num_init // len(times), 2)
            for k, t in enumerate(times):
                got = initial_points(scene.at_time(t), method=init, num=per, rng=seed + k)
                pts.append(got.points)
                cols.append(got.colors)
                ts.append(np.full(len(got.points), t))
                sources.add(got.source)
            model = cls.from_points(
                np.concatenate(pts),
                np.concatenate(ts),
                np.concatenate(cols),
                time_scale=_release_scale(times) if time_scale is None else time_scale * step_t,
            )
        # the temporal means are a leaf of their own, so that Adam gives them their rate
        p = {k: v for k, v in model.params.items() if k != "means"}
        p["means"] = model.params["means"][:, :3]
        p["times"] = model.params["means"][:, 3:]
        for k in p:
            p[k] = p[k].detach().clone().requires_grad_(True)
        extent = scene_extent(scene.cameras)
        stop = int(0.6 * iters)
        strategy = SpaceTimeDensify(
            start=min(100, stop), stop=stop, every=100, max_gaussians=max_gaussians
        )
        cfg = FitConfig(
            iters=iters, seed=seed, background=scene.background, densify=strategy, batch=batch
        )
        bg = torch.tensor(scene.background, dtype=torch.float32)
        targets = torch.from_numpy(scene.images)
        groups = [
            {"params": [p["means"]], "lr": cfg.lr_means * extent, "name": "means"},
            {"params": [p["times"]], "lr": lr_time, "name": "times"},
            {"params": [p["scales"]], "lr": cfg.lr_scales, "name": "scales"},
            {"params": [p["quats_left"]], "lr": lr_rotation, "name": "quats_left"},
            {"params": [p["quats_right"]], "lr": lr_rotation, "name": "quats_right"},
            {"params": [p["opacities"]], "lr": cfg.lr_opacities, "name": "opacities"},
            {"params": [p["sh0"]], "lr": cfg.lr_sh0, "name": "sh0"},
            {"params": [p["shN"]], "lr": cfg.lr_sh0 / 20, "name": "shN"},
        ]
        knn: dict[str, Tensor] = {}

        def find_neighbours(step: int = -1) -> None:
            """Space-time neighbours: at the start and after each densification."""
            m4 = torch.cat([p["means"], p["times"]], dim=1).detach()
            knn["index"] = _space_time_neighbours(m4, extent, neighbours)

        find_neighbours()

        def render_view(i: int):
            view = dict(p, means=torch.cat([p["means"], p["times"]], dim=1))
            out = render_4d(view, scene.cameras[i], float(scene.times[i]), background=bg)
            return out, targets[i]

        def regularise(step: int):
            cov = covariance_4d(p["quats_left"], p["quats_right"], torch.exp(p["scales"]))
            vel = cov[:, :3, 3] / cov[:, 3, 3].clamp_min(1e-12)[:, None]
            return consistency_weight * consistency_loss(
                vel, knn["index"]
            ) + entropy_weight * opacity_entropy_loss(torch.sigmoid(p["opacities"]))

        losses = run_fit(
            p,
            groups,
            len(scene.images),
            render_view,
            cfg,
            extent=extent,
            extra_loss=regularise,
            callback=callback,
            on_densify=find_neighbours,
        )
        p["means"] = torch.cat([p["means"], p["times"]], dim=1)
        model.params = {k: p[k].detach() for k in PARAMS_4D}
        model.meta = {
            **scene.fit_meta(iters, times=times),
            "batch": int(batch),
            "init": "+".join(sorted(sources)) if seq_source is None else f"sequence {seq_source}",
            "weights": [consistency_weight, entropy_weight],
            "final_loss": losses[-1],
        }
        return model


def _release_scale(times: np.ndarray) -> float:
    """Initial temporal standard deviation of the authors' release of [1]_: sqrt(span / 5)."""
    return float(np.sqrt((times[-1] - times[0]) / 5.0))


def _space_time_neighbours(means: Tensor, extent: float, k: int) -> Tensor:
    """K nearest neighbours in (x, y, z, extent * t) (time scaled to the scene size)."""
    from scipy.spatial import cKDTree

    pts = means.numpy().astype(np.float64).copy()
    pts[:, 3] *= extent
    k = int(min(k, len(pts) - 1))
    _, idx = cKDTree(pts).query(pts, k=k + 1)
    return torch.from_numpy(idx[:, 1:].astype(np.int64))


MODELS.register(
    "gauss4d",
    Gauss4D,
    summary="4D Gaussians sliced in time (Yang et al. 2024, 4D-Rotor losses)",
)
