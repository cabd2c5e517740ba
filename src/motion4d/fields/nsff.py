"""The ``nsff`` model: neural scene flow fields (Li et al. [1]_) on factorised planes.

The dynamic branch of `motion4d.fields._common.FieldModel` also predicts, at every
point and time, the forward and backward 3D scene flow to the neighbouring training
times (``f_fw``, ``f_bw``, world units per time step) and two disocclusion weights
``w_fw, w_bw`` in [0, 1] ([1]_ section 3.1). As in [1]_ (section 3.2 and its code),
the dynamic branch is a complete model of the scene on its own: it is rendered alone
(densities ``sigma_d`` only) for every loss that involves the scene flow, and the
combined static + dynamic rendering is used for the photometric loss at the reference
time only. Losses on top of those of ``kplanes``:

* dynamic rendering: the photometric and inverse-depth losses of the dynamic branch
  alone at the reference time (``dynamic``; without it the static branch explains the
  moving objects too, the dynamic share on them falls to a few per cent and the scene
  flow gets no gradient);
* temporal photometric consistency ([1]_ eq. 8-9): a ray of image ``i`` is rendered
  by the dynamic branch at the neighbouring time ``j`` with its samples moved by
  ``f_{i->j}``; the error to image ``i`` is weighted by the rendered disocclusion
  weight ``W``, plus ``beta (1 - W)`` so the weights cannot all vanish;
* cycle consistency ([1]_ eq. 10): ``f_{j->i}(x + f_{i->j}(x)) = -f_{i->j}(x)``,
  weighted by the disocclusion weight;
* 2D flow guidance ([1]_ eq. 12): the dynamic branch's expected surface point moved
  by the scene flow, projected into the camera of time ``j``, must land where the
  optical flow of the training video (`motion4d.flow.estimate_flow`, same camera,
  neighbouring time) says: an L1 error in pixels (weight 0.02 as in [1]_'s code),
  decaying by 10 over the fit (a data-driven prior, as in [1]_);
* depth guidance: the inverse-depth loss of ``kplanes`` on the scene's depth;
* scene-flow priors ([1]_ eq. 13): small flow and temporal smoothness
  (``f_fw + f_bw = 0`` for constant velocity).

Static / dynamic blending in the combined rendering is the additive density
composition of `motion4d.fields._common.FieldModel` (as in D^2NeRF) rather than
NSFF's blending weight ``v``. Products: `NSFF.render` (new views, new times),
`NSFF.render_flow` (the 2D optical flow induced by the scene flow of the dynamic
branch between two cameras / times) and particles (`means_at`): expected surface
points of reference rays at the first training time, advected through the training
times by the forward scene flow (each step scaled by the dynamic share of the density
at the point), linear in between.

References
----------
.. [1] Z. Li, S. Niklaus, N. Snavely, O. Wang, "Neural Scene Flow Fields for
   Space-Time View Synthesis of Dynamic Scenes", CVPR 2021.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import Tensor

from motion4d.fields._common import FieldModel
from motion4d.fields.rendering import camera_rays, composite
from motion4d.fourd.model import MODELS
from motion4d.types import Camera

__all__ = ["NSFF"]

#: Default NSFF loss weights (``FieldConfig.extra`` keys).
NSFF_DEFAULTS = {
    "dynamic": 1.0,
    "warp": 1.0,
    "disocclusion": 0.1,
    "cycle": 0.1,
    "flow2d": 0.02,
    "flow_small": 0.01,
    "flow_smooth": 0.01,
    "flow_method": "fast",
}


def _project(points: Tensor, K: Tensor, R: Tensor, t: Tensor) -> Tensor:
    """Pixel coordinates (N, 2) of world points (N, 3) in per-point cameras."""
    x = torch.einsum("nij,nj->ni", R, points) + t
    uv = torch.einsum("nij,nj->ni", K, x)
    return uv[:, :2] / uv[:, 2:3].clamp_min(1e-6)


class NSFF(FieldModel):
    """Neural scene flow fields on K-planes (see the module docstring)."""

    model_type = "nsff"
    dynamic_extra = 8

    def __init__(self, config, box, meta, *, seed: int = 0):
        super().__init__(config, box, meta, seed=seed)
        self.particles = np.zeros((0, 0, 3), np.float32)
        last = self.dynamic_field.mlp[-1]
        with torch.no_grad():  # the scene flow starts at exactly zero
            last.weight[4:10] = 0.0
            last.bias[4:10] = 0.0

    def opt(self, key: str) -> Any:
        """An NSFF option (``FieldConfig.extra``) or its default."""
        return self.config.extra.get(key, NSFF_DEFAULTS[key])

    @property
    def time_step(self) -> float:
        """Spacing of the training times (the unit of the scene flow)."""
        ts = self.times
        return float(np.min(np.diff(ts))) if len(ts) > 1 else 1.0

    def flows(self, extra: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """``(f_fw, f_bw, w_fw, w_bw)`` from the raw dynamic outputs (..., 8).

        The scene flow is ``r tanh(raw)``, r the radius of the scene's core sphere: as
        [1]_'s ``tanh`` in NDC, a flow per time step of at most the scene's extent.
        """
        r = self.box.radius
        return (
            r * torch.tanh(extra[..., 0:3]),
            r * torch.tanh(extra[..., 3:6]),
            torch.sigmoid(extra[..., 6] + 2.0),
            torch.sigmoid(extra[..., 7] + 2.0),
        )

    # -- fitting -----------------------------------------------------------------------

    def prepare(self, scene: Any, data: dict) -> None:
        """Neighbours in time of each image (same camera) and their optical flow."""
        from motion4d.flow import estimate_flow

        n = len(scene.images)
        nxt = np.full(n, -1)
        prv = np.full(n, -1)
        views = scene.views
        for v in np.unique(views):
            idx = np.flatnonzero(views == v)
            idx = idx[np.argsort(scene.times[idx], kind="stable")]
            nxt[idx[:-1]] = idx[1:]
            prv[idx[1:]] = idx[:-1]
        h, w = scene.height, scene.width
        fw = np.zeros((n, h, w, 2), np.float32)
        bw = np.zeros((n, h, w, 2), np.float32)
        method = self.opt("flow_method")
        for i in range(n):
            if nxt[i] >= 0:
                fw[i] = estimate_flow(scene.images[i], scene.images[nxt[i]], method=method)
            if prv[i] >= 0:
                bw[i] = estimate_flow(scene.images[i], scene.images[prv[i]], method=method)
        hw = h * w
        data["nsff_next"] = torch.as_tensor(np.repeat(nxt, hw))
        data["nsff_prev"] = torch.as_tensor(np.repeat(prv, hw))
        data["nsff_flow_fw"] = torch.as_tensor(fw.reshape(-1, 2))
        data["nsff_flow_bw"] = torch.as_tensor(bw.reshape(-1, 2))
        ys, xs = np.mgrid[0:h, 0:w]
        pix = np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], 1).astype(np.float32)
        data["nsff_pixel"] = torch.as_tensor(np.tile(pix, (n, 1)))
        self._cams = {
            "K": torch.as_tensor(np.stack([c.K for c in scene.cameras]), dtype=torch.float32),
            "R": torch.as_tensor(np.stack([c.R for c in scene.cameras]), dtype=torch.float32),
            "t": torch.as_tensor(np.stack([c.t for c in scene.cameras]), dtype=torch.float32),
            "time": torch.as_tensor(scene.times, dtype=torch.float32),
        }

    def extra_losses(self, batch: dict, out: dict, step: int, iters: int) -> dict[str, Tensor]:
        """Dynamic-only render, warped photometric, disocclusion, cycle, 2D flow, priors."""
        smp, q = out["samples"], out["query"]
        bg = self.background_tensor()
        f_fw, f_bw, w_fw, w_bw = self.flows(q["extra"])
        # the dynamic branch alone renders the reference image and its depth ([1]_ code)
        w_d, _, left_d = composite(q["sigma_d"], smp.delta)
        color_d = (w_d[..., None] * q["rgb_d"]).sum(-2) + left_d[:, None] * bg
        losses = {"dynamic_photo": self.opt("dynamic") * ((color_d - batch["rgb"]) ** 2).mean()}
        if batch.get("depth") is not None:
            d = batch["depth"]
            good = torch.isfinite(d) & (d > 0)
            disp = (w_d / smp.t).sum(-1)
            err_d = (disp - 1.0 / d.clamp_min(1e-3))[good].abs().mean()
            losses["dynamic_depth"] = self.config.depth * err_d
        # one neighbour per ray: forward where there is a next image (or at random)
        has_n, has_p = batch["nsff_next"] >= 0, batch["nsff_prev"] >= 0
        fwd = has_n & (~has_p | (torch.rand(len(has_n)) < 0.5))
        ok = has_n | has_p
        j = torch.where(fwd, batch["nsff_next"], batch["nsff_prev"]).clamp_min(0)
        f_ij = torch.where(fwd[:, None, None], f_fw, f_bw)
        w_ij = torch.where(fwd[:, None], w_fw, w_bw)
        t_j = self._cams["time"][j]
        # the dynamic branch at time j along the ray warped by the scene flow ([1]_ eq. 8)
        qj = self.query(smp.points + f_ij, t_j[:, None].expand(smp.t.shape))
        weights, _, left = composite(qj["sigma_d"], smp.delta)
        color = (weights[..., None] * qj["rgb_d"]).sum(-2) + left[:, None] * bg
        W = (weights * w_ij).sum(-1)
        okf = ok.float()
        err = ((color - batch["rgb"]) ** 2).sum(-1)
        losses["warp"] = self.opt("warp") * (okf * W * err).mean()
        losses["disocclusion"] = self.opt("disocclusion") * (okf * (1 - W)).mean()
        fj_fw, fj_bw, _, _ = self.flows(qj["extra"])
        f_ji = torch.where(fwd[:, None, None], fj_bw, fj_fw)
        live = (q["sigma_d"] > 0).float() * okf[:, None]
        cyc = ((f_ij + f_ji).abs().sum(-1) * w_ij * live).sum() / live.sum().clamp_min(1)
        losses["cycle"] = self.opt("cycle") * cyc / self.box.radius
        # 2D flow guidance ([1]_ eq. 12): the dynamic branch's expected point, moved by f
        acc = w_d.sum(-1, keepdim=True).clamp_min(1e-6)
        x_j = (w_d[..., None] * (smp.points + f_ij)).sum(-2) / acc
        uv = _project(x_j, self._cams["K"][j], self._cams["R"][j], self._cams["t"][j])
        target = batch["nsff_pixel"] + torch.where(
            fwd[:, None], batch["nsff_flow_fw"], batch["nsff_flow_bw"]
        )
        decay = 0.1 ** (step / max(iters, 1))
        size = float(max(self.meta["width"], self.meta["height"]))
        # L1 pixel error, capped (points behind camera j)
        px = (uv - target).abs().sum(-1).clamp_max(0.25 * size)
        ferr = (px * okf * (acc[:, 0] > 0.5).float()).mean()
        losses["flow2d"] = self.opt("flow2d") * decay * ferr
        losses["flow_small"] = (
            self.opt("flow_small")
            * ((f_fw.abs() + f_bw.abs()).sum(-1) * live).mean()
            / self.box.radius
        )
        losses["flow_smooth"] = (
            self.opt("flow_smooth")
            * (((f_fw + f_bw) ** 2).sum(-1) * live).mean()
            / self.box.radius**2
        )
        return losses

    def finish(self, scene: Any, data: dict, num: int = 4096) -> None:
        """Reference rays, then particles advected through the training times."""
        super().finish(scene, data, num)
        self.meta["times"] = [float(v) for v in scene.unique_times]
        self._cams = None
        self.particles = self.advect(self.surface_points(float(scene.unique_times[0])))

    def advect(self, points: Tensor) -> np.ndarray:
        """Positions (T, N, 3) of `points` (at the first training time) at every training time."""
        out = [points]
        p = points
        ts = self.times
        with torch.no_grad():
            for k in range(len(ts) - 1):
                q = self.query(p, float(ts[k]), mask=torch.ones(len(p), dtype=torch.bool))
                f_fw = self.flows(q["extra"])[0]
                share = q["sigma_d"] / (q["sigma_s"] + q["sigma_d"]).clamp_min(1e-8)
                steps = (ts[k + 1] - ts[k]) / self.time_step
                p = p + steps * share[:, None] * f_fw
                out.append(p)
        return torch.stack(out).numpy().astype(np.float32)

    def means_at(self, t: float) -> np.ndarray:
        """Flow-advected particles at time `t` (linear between training times)."""
        t = self.check_time(t)
        ts = self.times
        k = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2))
        a = float(np.clip((t - ts[k]) / max(ts[k + 1] - ts[k], 1e-12), 0.0, 1.0))
        return ((1 - a) * self.particles[k] + a * self.particles[k + 1]).astype(np.float32)

    def extra_arrays(self) -> dict[str, np.ndarray]:
        """The advected particles."""
        return {"particles": self.particles}

    def load_extra(self, arrays: dict[str, np.ndarray]) -> None:
        """Restore the particles."""
        self.particles = np.asarray(arrays["particles"], np.float32)

    # -- products ----------------------------------------------------------------------

    def render_flow(self, camera: Camera, t: float, camera_to: Camera, t_to: float) -> np.ndarray:
        """The 2D flow (H, W, 2) from `camera` at `t` to `camera_to` at `t_to`.

        Each pixel's expected surface point under the dynamic branch alone, moved by
        the scene flow (forward or backward, scaled linearly by ``(t_to - t) / time
        step``), is projected into `camera_to`; the flow is that position minus the
        pixel centre (as the optical flow of [1]_'s code).
        """
        t = self.check_time(t)
        t_to = self.check_time(t_to)
        o, d = camera_rays(camera)
        steps = (t_to - t) / self.time_step
        cols = []
        with torch.no_grad():
            for i in range(0, len(o), 4096):
                r = self.render_rays(o[i : i + 4096], d[i : i + 4096], t)
                smp, q = r["samples"], r["query"]
                f_fw, f_bw, _, _ = self.flows(q["extra"])
                f = (f_fw if steps >= 0 else f_bw) * abs(steps)
                w_d = composite(q["sigma_d"], smp.delta)[0]
                x = (w_d[..., None] * (smp.points + f)).sum(-2)
                cols.append(x / w_d.sum(-1).clamp_min(1e-6)[:, None])
        x = torch.cat(cols).numpy().astype(np.float64)
        cam = x @ camera_to.R.T + camera_to.t
        uv = cam @ camera_to.K.T
        uv = uv[:, :2] / np.maximum(uv[:, 2:3], 1e-6)
        h, w = camera.height, camera.width
        ys, xs = np.mgrid[0:h, 0:w]
        pix = np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], 1)
        flow = (uv - pix).reshape(h, w, 2).astype(np.float32)
        if not math.isfinite(float(np.abs(flow).sum())):
            flow = np.nan_to_num(flow)
        return flow


MODELS.register(
    "nsff",
    NSFF,
    summary="neural scene flow fields (Li et al. 2021) on K-planes: scene flow, rendered 2D flow",
)
