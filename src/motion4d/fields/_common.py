"""The shared machinery of the space-time fields: static + dynamic planes, fit, I/O.

`FieldModel` is the `motion4d.fourd.model.Model4D` of a radiance field: a static
branch (space planes only, `motion4d.fields.planes.PlaneField`) and a dynamic branch
(space and space-time planes), composited along each ray by adding their densities
(the static / dynamic decomposition of D^2NeRF [1]_ and NSFF [2]_; the colour of a
sample is the density-weighted mean of the two colours). Subclasses add outputs and
losses (`motion4d.fields.nsff`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import numpy as np
import torch
from torch import Tensor

from motion4d.fields.planes import PlaneField, plane_tv, time_smoothness
from motion4d.fields.rendering import (
    OccupancyGrid,
    SceneBox,
    camera_rays,
    composite,
    sample_ray,
)
from motion4d.fourd.gaussians import Gaussians, logit, rgb_to_sh0
from motion4d.fourd.initialization import common_view_points
from motion4d.fourd.model import Model4D
from motion4d.fourd.raster import RenderOutput
from motion4d.types import Camera


@dataclass
class FieldConfig:
    """Sizes and loss weights of a field model (saved with it; see `FieldModel.fit`).

    Loss weights: photometric MSE (1); ``depth`` the L1 error of inverse expected depth
    where the scene has depth; ``empty`` the opacity of samples in free space (in front
    of the depth surface minus a margin, and along rays whose pixel shows the
    background colour when there is no depth); ``static`` the L1 opacity of the
    dynamic branch (the static branch must explain what does not move); ``tv`` plane
    total variation; ``time_smooth`` second differences along time.
    """

    resolutions: tuple[int, ...] = (32, 64, 128)
    features: int = 8
    hidden: int = 64
    time_resolution: int = 0  # 0: the number of training times
    rays: int = 512
    n_near: int = 4
    n_core: int = 64
    n_far: int = 12
    lr_planes: float = 0.02
    lr_mlp: float = 0.005
    depth: float = 0.1
    empty: float = 0.01
    static: float = 0.002
    tv: float = 2e-4
    time_smooth: float = 1e-2
    occ_resolution: int = 64
    occ_every: int = 100
    occ_warmup: int = 200
    extra: dict = field(default_factory=dict)


def scene_box(scene: Any) -> SceneBox:
    """The contraction of a scene: core sphere at the cameras' common target."""
    cams = scene.cameras
    centres = np.array([-(c.R.T @ c.t) for c in cams])
    if scene.depths is not None:  # centre on the depth points near the look point
        pts = []
        for cam, d in zip(cams, scene.depths, strict=True):
            o, dirs = camera_rays(cam)
            z = torch.as_tensor(d.reshape(-1))
            pts.append((o + dirs * z[:, None]).numpy()[:: max(1, d.size // 500)])
        pts = np.concatenate(pts)
        target = np.median(pts, axis=0)
    else:
        imgs = [np.zeros((c.height, c.width, 3)) for c in cams]
        pts = common_view_points(cams, imgs, 256, rng=0)[0]
        target = np.median(pts, axis=0) if len(pts) else centres.mean(0)
    return SceneBox.from_cameras(cams, np.asarray(target, dtype=np.float64))


class FieldModel(Model4D):
    """Static + dynamic factorised-plane radiance field (base of ``kplanes`` / ``nsff``)."""

    model_type: ClassVar[str] = ""
    min_times: ClassVar[int] = 2
    #: Extra raw outputs of the dynamic branch.
    dynamic_extra: ClassVar[int] = 0

    def __init__(self, config: FieldConfig, box: SceneBox, meta: dict, *, seed: int = 0):
        self.config = config
        self.box = box
        self.meta = meta
        tres = config.time_resolution
        self.static_field = PlaneField(
            config.resolutions, config.features, None, hidden=config.hidden, seed=seed
        )
        self.dynamic_field = PlaneField(
            config.resolutions,
            config.features,
            tres,
            hidden=config.hidden,
            extra=self.dynamic_extra,
            density_bias=-3.0,
            seed=seed + 1,
        )
        step = 2 * box.radius / config.n_core
        self.occupancy = OccupancyGrid(config.occ_resolution, 0.01, step)
        self.ref_origins = torch.zeros(0, 3)
        self.ref_dirs = torch.zeros(0, 3)

    # -- field queries -----------------------------------------------------------------

    def query(self, points: Tensor, t: Tensor | float, mask: Tensor | None = None) -> dict:
        """Both branches at world `points` (..., 3), time `t` (scalar or (...,)).

        Returns a dict of ``sigma_s, rgb_s, sigma_d, rgb_d, extra`` (zeros outside
        `mask`, which defaults to the occupancy grid's occupied cells).
        """
        shape = points.shape[:-1]
        coords = self.box.contract(points.reshape(-1, 3))
        if mask is None:
            mask = self.occupancy.occupied(coords)
        else:
            mask = mask.reshape(-1)
        tt = torch.as_tensor(t, dtype=torch.float32).expand(shape).reshape(-1)
        n = coords.shape[0]
        out = {
            "sigma_s": coords.new_zeros(n),
            "rgb_s": coords.new_zeros(n, 3),
            "sigma_d": coords.new_zeros(n),
            "rgb_d": coords.new_zeros(n, 3),
            "extra": coords.new_zeros(n, self.dynamic_extra),
        }
        if mask.any():
            c = coords[mask]
            s, rgb, _ = self.static_field(c)
            c4 = torch.cat([c, (2.0 * tt[mask] - 1.0)[:, None]], dim=1)
            sd, rgbd, ex = self.dynamic_field(c4)
            out["sigma_s"] = out["sigma_s"].index_put((mask,), s)
            out["rgb_s"] = out["rgb_s"].index_put((mask,), rgb)
            out["sigma_d"] = out["sigma_d"].index_put((mask,), sd)
            out["rgb_d"] = out["rgb_d"].index_put((mask,), rgbd)
            out["extra"] = out["extra"].index_put((mask,), ex)
        return {k: v.reshape(*shape, *v.shape[1:]) for k, v in out.items()}

    def render_rays(
        self, origins: Tensor, dirs: Tensor, t: Tensor | float, *, jitter: bool = False
    ) -> dict:
        """Volume-render rays at time(s) `t`: colour, alpha, depth, weights and samples."""
        cfg = self.config
        smp = sample_ray(
            self.box,
            origins,
            dirs,
            n_near=cfg.n_near,
            n_core=cfg.n_core,
            n_far=cfg.n_far,
            jitter=jitter,
        )
        tt = torch.as_tensor(t, dtype=torch.float32)
        if tt.ndim == 1:
            tt = tt[:, None].expand(smp.t.shape)
        q = self.query(smp.points, tt)
        sigma = q["sigma_s"] + q["sigma_d"]
        weights, _, left = composite(sigma, smp.delta)
        share = q["sigma_d"] / sigma.clamp_min(1e-8)
        rgb = q["rgb_s"] * (1 - share[..., None]) + q["rgb_d"] * share[..., None]
        acc = weights.sum(-1)
        color = (weights[..., None] * rgb).sum(-2) + left[:, None] * self.background_tensor()
        depth = (weights * smp.t).sum(-1) / acc.clamp_min(1e-8)
        return {
            "color": color,
            "alpha": acc,
            "depth": depth,
            "weights": weights,
            "share": share,
            "samples": smp,
            "query": q,
        }

    def render(
        self, camera: Camera, t: float = 0.0, *, background: Tensor | None = None
    ) -> RenderOutput:
        """Render `camera` at time `t` (rays in chunks; no gradients)."""
        t = self.check_time(t)
        o, d = camera_rays(camera)
        cols, alps, deps = [], [], []
        with torch.no_grad():
            for i in range(0, len(o), 4096):
                r = self.render_rays(o[i : i + 4096], d[i : i + 4096], t)
                cols.append(r["color"])
                alps.append(r["alpha"])
                deps.append(r["depth"])
        h, w = camera.height, camera.width
        color = torch.cat(cols).reshape(h, w, 3)
        alpha = torch.cat(alps).reshape(h, w)
        if background is not None:
            color = color + (1 - alpha[..., None]) * (background - self.background_tensor())
        return RenderOutput(color, alpha, torch.cat(deps).reshape(h, w), None)

    # -- particles ---------------------------------------------------------------------

    def surface_points(self, t: float) -> Tensor:
        """Expected ray-termination points at time `t` of the stored reference rays."""
        with torch.no_grad():
            r = self.render_rays(self.ref_origins, self.ref_dirs, t)
        return self.ref_origins + self.ref_dirs * r["depth"][:, None]

    def gaussians_at(self, t: float) -> Gaussians:
        """The particles of `means_at` as small isotropic Gaussians with the field colour."""
        t = self.check_time(t)
        means = torch.as_tensor(self.means_at(t), dtype=torch.float32)
        with torch.no_grad():
            q = self.query(means, t, mask=torch.ones(len(means), dtype=torch.bool))
        sig = (q["sigma_s"] + q["sigma_d"]).clamp_min(1e-8)
        share = (q["sigma_d"] / sig)[:, None]
        rgb = (q["rgb_s"] * (1 - share) + q["rgb_d"] * share).numpy()
        n = len(means)
        scale = math.log(self.box.radius / 100.0)
        quats = torch.zeros(n, 4)
        quats[:, 0] = 1
        return Gaussians(
            means,
            torch.full((n, 3), scale),
            quats,
            torch.full((n,), float(logit(0.9))),
            torch.as_tensor(rgb_to_sh0(rgb), dtype=torch.float32)[:, None, :],
        )

    # -- I/O ---------------------------------------------------------------------------

    def extra_arrays(self) -> dict[str, np.ndarray]:
        """Further arrays a subclass saves."""
        return {}

    def load_extra(self, arrays: dict[str, np.ndarray]) -> None:
        """Restore what `extra_arrays` saved."""

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plane and MLP tensors, occupancy grid and reference rays as numpy arrays."""
        out = {f"static.{k}": v.detach().numpy() for k, v in self.static_field.state_dict().items()}
        for k, v in self.dynamic_field.state_dict().items():
            out[f"dynamic.{k}"] = v.detach().numpy()
        out["occupancy"] = self.occupancy.density.numpy()
        out["occupancy_allowed"] = self.occupancy.allowed.numpy()
        out["ref_origins"] = self.ref_origins.numpy()
        out["ref_dirs"] = self.ref_dirs.numpy()
        out.update(self.extra_arrays())
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> FieldModel:
        """Rebuild from `to_arrays` output and the meta (config, scene box)."""
        try:
            cfg = dict(meta["field_config"])
            cfg["resolutions"] = tuple(cfg["resolutions"])
            model = cls(FieldConfig(**cfg), SceneBox.from_list(meta["scene_box"]), meta)
            for name, mod in (("static", model.static_field), ("dynamic", model.dynamic_field)):
                sd = {
                    k[len(name) + 1 :]: torch.as_tensor(v)
                    for k, v in arrays.items()
                    if k.startswith(name + ".")
                }
                mod.load_state_dict(sd)
            model.occupancy.density = torch.as_tensor(arrays["occupancy"])
            model.occupancy.allowed = torch.as_tensor(arrays["occupancy_allowed"]).bool()
            model.ref_origins = torch.as_tensor(arrays["ref_origins"])
            model.ref_dirs = torch.as_tensor(arrays["ref_dirs"])
            model.load_extra(arrays)
        except (KeyError, TypeError, RuntimeError) as err:
            msg = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise ValueError(f"corrupt {cls.model_type} model file ({msg})") from None
        return model

    # -- fitting -----------------------------------------------------------------------

    def parameters(self) -> list[dict]:
        """Adam parameter groups: planes and decoders."""
        cfg = self.config
        planes = list(self.static_field.grid.parameters()) + list(
            self.dynamic_field.grid.parameters()
        )
        mlps = list(self.static_field.mlp.parameters()) + list(self.dynamic_field.mlp.parameters())
        return [{"params": planes, "lr": cfg.lr_planes}, {"params": mlps, "lr": cfg.lr_mlp}]

    def regularisers(self) -> Tensor:
        """Plane TV and time smoothness, weighted ([1]_ of `motion4d.fields.planes`)."""
        cfg = self.config
        g_s, g_d = self.static_field.grid, self.dynamic_field.grid
        tv = plane_tv(g_s.space_planes() + g_d.space_planes())
        tv = tv + plane_tv(g_d.time_planes(), space_only_rows=True)
        return cfg.tv * tv + cfg.time_smooth * time_smoothness(g_d.time_planes())

    def base_losses(self, batch: dict, out: dict) -> dict[str, Tensor]:
        """Photometric, depth, empty-space and static losses of one ray batch."""
        cfg = self.config
        losses = {"photo": ((out["color"] - batch["rgb"]) ** 2).mean()}
        smp = out["samples"]
        alpha = 1.0 - torch.exp(-(out["query"]["sigma_s"] + out["query"]["sigma_d"]) * smp.delta)
        if batch.get("depth") is not None:
            d = batch["depth"]
            ok = torch.isfinite(d) & (d > 0)
            # expected inverse depth (disparity, bounded by 1 / near) against 1 / depth
            disp = (out["weights"] / smp.t).sum(-1)
            losses["depth"] = cfg.depth * (disp - 1.0 / d.clamp_min(1e-3))[ok].abs().mean()
            spacing = 2 * self.box.radius / cfg.n_core
            free = smp.t < (d[:, None] - 2 * spacing) * 0.98
            losses["empty"] = cfg.empty * (alpha * free)[:, :-1].sum(-1).mean()
        else:  # rays showing the background colour: free up to the far sample
            bg = self.background_tensor()
            free = ((batch["rgb"] - bg).abs().max(-1).values < 0.02)[:, None]
            losses["empty"] = cfg.empty * (alpha * free)[:, :-1].sum(-1).mean()
        alpha_d = 1.0 - torch.exp(-out["query"]["sigma_d"] * smp.delta)
        losses["static"] = cfg.static * alpha_d.sum(-1).mean()
        return losses

    def extra_losses(self, batch: dict, out: dict, step: int, iters: int) -> dict[str, Tensor]:
        """Further losses of a subclass (none here)."""
        return {}

    def prepare(self, scene: Any, data: dict) -> None:
        """Subclass hook before the first step (e.g. optical flow of the training video)."""

    def refresh_occupancy(self, times: np.ndarray, fraction: float = 0.25) -> None:
        """Re-evaluate the density of a random `fraction` of the cells at random times."""
        coords, idx = self.occupancy.cell_points(fraction)
        pick = torch.randint(0, len(times), (len(coords),))
        t = torch.as_tensor(np.asarray(times), dtype=torch.float32)[pick]
        with torch.no_grad():
            dens = []
            for i in range(0, len(coords), 65536):
                c = coords[i : i + 65536]
                s, _, _ = self.static_field(c)
                c4 = torch.cat([c, (2 * t[i : i + 65536] - 1)[:, None]], dim=1)
                sd, _, _ = self.dynamic_field(c4)
                dens.append(s + sd)
        self.occupancy.update(idx, torch.cat(dens))

    @classmethod
    def fit(
        cls,
        scene: Any,
        *,
        iters: int = 2000,
        seed: int = 0,
        callback: Any = None,
        **options: Any,
    ) -> FieldModel:
        """Fit the field to a `motion4d.fourd.data.SceneData` by random ray batches.

        Options are `FieldConfig` fields (``rays``, ``resolutions``, loss weights, ...);
        the Gaussian-model options ``init``, ``num_init`` and ``max_gaussians`` are
        accepted and ignored (a field needs no start points).
        """
        for k in ("init", "num_init", "max_gaussians"):
            options.pop(k, None)
        known = set(FieldConfig.__dataclass_fields__)
        bad = sorted(set(options) - known)
        if bad:
            raise ValueError(f"unknown {cls.model_type} option(s): {', '.join(bad)}")
        if int(iters) != iters or iters < 1:
            raise ValueError(f"iters must be an integer >= 1; got {iters!r}")
        cls.check_scene(scene)
        torch.manual_seed(seed)
        cfg = FieldConfig(**options)
        if cfg.time_resolution <= 0:
            cfg.time_resolution = max(2, len(scene.unique_times))
        box = scene_box(scene)
        meta = {
            **scene.fit_meta(iters),
            "seed": int(seed),
        }
        model = cls(cfg, box, meta, seed=seed)
        rays_o, rays_d = [], []
        for cam in scene.cameras:
            o, d = camera_rays(cam)
            rays_o.append(o)
            rays_d.append(d)
        hw = scene.width * scene.height
        data = {
            "origins": torch.cat(rays_o),
            "dirs": torch.cat(rays_d),
            "rgb": torch.as_tensor(scene.images.reshape(-1, 3)),
            "time": torch.as_tensor(np.repeat(scene.times, hw), dtype=torch.float32),
            "image": torch.arange(len(scene.images)).repeat_interleave(hw),
            "depth": None
            if scene.depths is None
            else torch.as_tensor(scene.depths.reshape(-1), dtype=torch.float32),
        }
        if data["depth"] is not None:  # surfaces at any time bound the occupied cells
            pts = data["origins"] + data["dirs"] * data["depth"][:, None]
            model.occupancy.restrict(box.contract(pts[torch.isfinite(data["depth"])]))
        model.prepare(scene, data)
        opt = torch.optim.Adam(model.parameters(), eps=1e-15)
        warm = max(1, min(100, iters // 10))
        sched = torch.optim.lr_scheduler.LambdaLR(
            opt,
            lambda s: (
                min(1.0, (s + 1) / warm) * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * s / iters)))
            ),
        )
        n_rays = len(data["rgb"])
        times = scene.unique_times
        for step in range(iters):
            if step >= cfg.occ_warmup and step % cfg.occ_every == 0:
                model.refresh_occupancy(times)
            sel = torch.randint(0, n_rays, (cfg.rays,))
            batch = {k: None if v is None else v[sel] for k, v in data.items()}
            batch["index"] = sel
            out = model.render_rays(batch["origins"], batch["dirs"], batch["time"], jitter=True)
            losses = model.base_losses(batch, out)
            losses.update(model.extra_losses(batch, out, step, iters))
            loss = sum(losses.values()) + model.regularisers()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            if callback is not None:
                mse = float(losses["photo"].detach())
                callback(
                    step,
                    {
                        "loss": float(loss.detach()),
                        "psnr": -10 * math.log10(max(mse, 1e-10)),
                        "num": 0,
                    },
                )
        model.refresh_occupancy(times, 1.0)
        model.finish(scene, data)
        model.meta["field_config"] = asdict(cfg)
        model.meta["scene_box"] = box.to_list()
        return model

    def finish(self, scene: Any, data: dict, num: int = 4096) -> None:
        """Pick the reference rays of the particles.

        Training rays of the first time whose surface at that time lies inside the
        core sphere (at most `num`).
        """
        first = np.flatnonzero(np.isclose(scene.times, scene.unique_times[0]))
        hw = scene.width * scene.height
        idx = torch.cat([torch.arange(i * hw, (i + 1) * hw) for i in first])
        gen = torch.Generator().manual_seed(0)
        idx = idx[torch.randperm(len(idx), generator=gen)[: 4 * num]]
        o, d = data["origins"][idx], data["dirs"][idx]
        with torch.no_grad():
            r = self.render_rays(o, d, float(scene.unique_times[0]))
        p = o + d * r["depth"][:, None]
        c = torch.as_tensor(self.box.centre, dtype=torch.float32)
        inside = (torch.linalg.vector_norm(p - c, dim=1) < self.box.radius) & (r["alpha"] > 0.5)
        if not inside.any():  # an unfitted field: keep the rays anyway
            inside = torch.ones_like(inside)
        self.ref_origins = o[inside][:num].contiguous()
        self.ref_dirs = d[inside][:num].contiguous()
