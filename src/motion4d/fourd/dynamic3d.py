"""The ``dynamic3d`` model: Dynamic 3D Gaussians (Luiten et al. [1]_).

Every Gaussian has a centre and a rotation per training time; colour, opacity and
scale are shared by all times. The first time is fitted as static 3DGS with adaptive
density control (`motion4d.fourd.fitting.fit_static`); the set is then fixed and each
later time is initialised by constant velocity from the two before (positions
``2 x_{t-1} - x_{t-2}``, rotations ``q_{t-1} q_{t-2}^{-1} q_{t-1}``) and optimised with
the photometric loss plus the physically based priors of [1]_ (section 4) over the k
nearest neighbours j of each Gaussian i, fixed at the first time with weights
``w_ij = exp(-lambda_w d_ij^2)``:

- local rigidity ``w_ij |(mu_j,t-1 - mu_i,t-1) - R_i,t-1 R_i,t^-1 (mu_j,t - mu_i,t)|``,
- rotation similarity ``w_ij |q_j,t q_j,t-1^-1 - q_i,t q_i,t-1^-1|``,
- long-term isometry ``w_ij | |mu_j,0 - mu_i,0| - |mu_j,t - mu_i,t| |``.

Loss-weight scaling
-------------------
[1]_ weighs these 4, 4 and 2 against an L1 photometric loss on 640 x 360 images of
scenes measured in metres, with ``lambda_w = 2000`` (1/m^2). At 96-128 px the same
weights froze a small test scene: a world displacement moves five times fewer pixels,
so the photometric gradient of a centre is five times weaker while the priors' are
unchanged. Here the two distance priors are measured in *pixels*: residual lengths are
divided by the world size of a pixel at the median depth of the Gaussians in the
training cameras (``rho = median z / f``), so a one-pixel violation costs the same at
every resolution and scene scale. Priors and photometric loss are both means (over the
``N k`` pairs, over the pixels), so their balance does not change with the Gaussian
count. ``lambda_w`` is expressed relative to the neighbour spacing, ``lambda_w =
1 / (2 h^2)`` with h the median distance to the k-th neighbour. The default weights
`rigidity_weight` 0.02 and `isometry_weight` 0.01 per pixel are the paper's 4 and 2 per
metre at the pixel size of its setting (about 1/200 m at 3 m); `rotation_weight` 0.5 is
an eighth of its 4 (rotation residuals are unitless, so pixel scaling does not apply).
None of them was tuned on the benchmark.

Time sampling and the start of each time
----------------------------------------
[1]_ fits 30 fps video, where a point moves well under a Gaussian's footprint between
two times, and starts each time by constant velocity. The second time has no velocity
to extrapolate (it starts at the first time's centres): with a motion of several pixels
per time its photometric steps recovered only part of it and the constant-velocity
extrapolation carried the shortfall on (at 13 times and 96 px, half the displacement at
the second time, 94 % by the last; ``benchmarks/RESULTS.md``). By default
(``motion_init="flow"``) each later time therefore starts from the previous centres
moved by the optical flow of every camera seen at both times, lifted to 3D by least
squares over the cameras (`motion4d.fourd.flow_lift.lift_flow`, scene flow from optical
flow as in Vedula et al. [2]_), with constant velocity kept for centres that no camera
sees (hidden centres take their neighbours' displacement first).
The rotations start from the same motion (``rotation_init="neighbours"``): each
Gaussian's previous rotation is turned by the least-squares rigid rotation of its
neighbours between the previous and the started centres (`neighbour_rotations`), the
rotation under which the local-rigidity prior is smallest. Started at the previous
rotation instead (constant velocity has no rotation rate at the second time), the
prior held back the turning objects: a Gaussian's rotation moves about ``lr_quats`` per
step, a fraction of the 0.17-0.25 rad per time of the synthetic rigid scene's box and
ball. The photometric steps and the priors then refine that start. ``motion_init="velocity"``
is [1]_'s start alone. Scenes with one camera per time (each time seen from a camera
the previous time did not use) have no flow pair and keep constant velocity.

References
----------
.. [1] J. Luiten, G. Kopanas, B. Leibe, D. Ramanan, "Dynamic 3D Gaussians: Tracking by
   Persistent Dynamic View Synthesis", 3DV 2024.
.. [2] S. Vedula, S. Baker, P. Rander, R. Collins, T. Kanade, "Three-Dimensional Scene
   Flow", IEEE TPAMI 27(3), 2005.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import Tensor

from motion4d._validate import check_choice
from motion4d.fourd.data import SceneData
from motion4d.fourd.fitting import FitConfig, Progress, fit_static, run_fit, scene_extent
from motion4d.fourd.flow_lift import lift_flow
from motion4d.fourd.gaussians import Gaussians
from motion4d.fourd.initialization import initial_points, sequence_points
from motion4d.fourd.model import MODELS, Model4D
from motion4d.fourd.projection import quat_to_rotmat
from motion4d.fourd.quaternion_ops import quat_conjugate, quat_multiply, quat_nlerp, quat_unit
from motion4d.fourd.static import static_fit_config
from motion4d.geometry.motion_fields import fit_rigid
from motion4d.geometry.rotations import matrix_to_quat
from motion4d.types import Camera

__all__ = ["DynamicGaussians", "neighbour_graph", "neighbour_rotations", "rigidity_losses"]


def neighbour_graph(means: np.ndarray, k: int = 20) -> tuple[Tensor, Tensor]:
    """K nearest neighbours of each centre and weights ``exp(-d^2 / (2 h^2))`` ([1]_).

    Parameters
    ----------
    means : ndarray of shape (N, 3)
    k : int, default 20
        At most N - 1.

    Returns
    -------
    index : Tensor of shape (N, k), int64
    weights : Tensor of shape (N, k)
        h is the median distance to the k-th neighbour (``lambda_w = 1 / (2 h^2)``).
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(means, dtype=np.float64)
    k = int(min(k, len(pts) - 1))
    if k < 1:
        raise ValueError(f"need at least 2 Gaussians for the neighbour graph; got {len(pts)}")
    d, idx = cKDTree(pts).query(pts, k=k + 1)
    d, idx = d[:, 1:], idx[:, 1:]
    h = max(float(np.median(d[:, -1])), 1e-12)
    w = np.exp(-(d**2) / (2 * h * h))
    return torch.from_numpy(idx.astype(np.int64)), torch.from_numpy(w.astype(np.float32))


def rigidity_losses(
    means: Tensor,
    quats: Tensor,
    prev_means: Tensor,
    prev_quats: Tensor,
    first_means: Tensor,
    neighbours: Tensor,
    weights: Tensor,
) -> tuple[Tensor, Tensor, Tensor]:
    """Local rigidity, rotation similarity and long-term isometry of [1]_ (section 4).

    Parameters
    ----------
    means, quats : Tensor of shape (N, 3), (N, 4)
        This time's centres and rotations (w, x, y, z).
    prev_means, prev_quats : Tensor
        The previous time's (constants).
    first_means : Tensor of shape (N, 3)
        The first time's centres (constants).
    neighbours : Tensor of shape (N, k), int64
    weights : Tensor of shape (N, k)

    Returns
    -------
    rigidity, rotation, isometry : Tensor
        Weighted means over the pairs; the two distance terms in the units of the means.
    """
    wsum = weights.sum()
    q = quat_unit(quats)
    qp = quat_unit(prev_quats)
    rel_cur = means[neighbours] - means[:, None]
    rel_prev = prev_means[neighbours] - prev_means[:, None]
    # R_i,t-1 R_i,t^-1 maps this time's offsets back to the previous frame of i
    rot = quat_to_rotmat(qp) @ quat_to_rotmat(q).transpose(-1, -2)
    back = torch.einsum("nij,nkj->nki", rot, rel_cur)
    rigid = (weights * torch.linalg.vector_norm(rel_prev - back, dim=-1)).sum() / wsum
    qrel = quat_multiply(q, quat_conjugate(qp))
    rotation = (
        weights * torch.linalg.vector_norm(qrel[neighbours] - qrel[:, None], dim=-1)
    ).sum() / wsum
    d0 = torch.linalg.vector_norm(first_means[neighbours] - first_means[:, None], dim=-1)
    dt = torch.linalg.vector_norm(rel_cur, dim=-1)
    iso = (weights * (d0 - dt).abs()).sum() / wsum
    return rigid, rotation, iso


def neighbour_rotations(
    prev_means: Tensor, means: Tensor, neighbours: Tensor, weights: Tensor
) -> Tensor:
    """Rotation of each centre's neighbourhood between two times (w, x, y, z).

    The weighted least-squares rigid motion of the k neighbours j of centre i
    (`motion4d.geometry.motion_fields.fit_rigid`, weights ``w_ij`` of
    `neighbour_graph`) from `prev_means` to `means`: the rotation ``R_i`` for which the
    local-rigidity prior of [1]_ is smallest at the given centres.

    Parameters
    ----------
    prev_means, means : Tensor of shape (N, 3)
    neighbours : Tensor of shape (N, k), int64
    weights : Tensor of shape (N, k)

    Returns
    -------
    Tensor of shape (N, 4)
        Unit quaternions with w >= 0.
    """
    nb = neighbours.numpy()
    src = prev_means.detach().numpy().astype(np.float64)[nb]
    dst = means.detach().numpy().astype(np.float64)[nb]
    # a tiny floor keeps a neighbourhood whose weights all underflow well posed
    rot, _ = fit_rigid(src, dst, weights.numpy().astype(np.float64) + 1e-12)
    return torch.from_numpy(matrix_to_quat(rot)).float()


def _pixel_size(means: np.ndarray, cameras: tuple[Camera, ...]) -> float:
    """World size of one pixel at the median depth of the centres in the cameras."""
    zs, fs = [], []
    for cam in cameras:
        z = means @ cam.R[2] + cam.t[2]
        z = z[z > 0]
        if len(z):
            zs.append(np.median(z))
            fs.append(0.5 * (cam.K[0, 0] + cam.K[1, 1]))
    if not zs:
        return 1.0
    return float(np.median(zs) / np.median(fs))


def _flow_start(
    prev: Gaussians,
    before: SceneData,
    after: SceneData,
    fallback: Tensor,
    neighbours: Tensor,
    weights: Tensor,
    background: Tensor,
    passes: int = 2,
) -> Tensor:
    """Centres at a new time: the previous ones moved by the flow of each camera.

    The optical flow (`motion4d.flow.estimate_flow`, occlusions removed by the
    forward-backward check) of every camera seen at both times is lifted to 3D
    displacements of the previous centres (`motion4d.fourd.flow_lift.lift_flow`; a
    centre counts in a camera where it lies on the rendered surface, within three of
    its standard deviations). Centres no camera sees take the weighted mean
    displacement of their seen neighbours; those with none keep `fallback` (the
    constant-velocity prediction). Each further pass renders the moved centres in the
    new time's cameras and lifts the flow from those renders to the new images (the
    residual motion: the variational flow's smoothing shortens small moving objects'
    flow by about a tenth, measured on the synthetic rigid scene); a pass is kept only
    when it lowers the L1 error of those renders (a poor first-time fit renders too
    badly to measure a residual).
    """
    pairs = [
        (i, int(np.flatnonzero(after.views == v)[0]))
        for i, v in enumerate(before.views)
        if v >= 0 and (after.views == v).sum() == 1
    ]
    if not pairs:
        return fallback
    p = prev.params
    sources = [before.images[i] for i, _ in pairs]
    src_cams = [before.cameras[i] for i, _ in pairs]
    dst_cams = [after.cameras[j] for _, j in pairs]
    targets = [after.images[j] for _, j in pairs]

    def moved_by(g: Gaussians, disp: np.ndarray, moved: np.ndarray, start: Tensor) -> Tensor:
        out = start.clone()
        sel = torch.from_numpy(moved)
        out[sel] = g.params["means"][sel] + torch.from_numpy(disp[moved]).float()
        return out

    def at(means: Tensor) -> Gaussians:
        return Gaussians(means, p["scales"], p["quats"], p["opacities"], p["sh0"], p["shN"])

    def error(means: Tensor) -> float:
        g = at(means)
        with torch.no_grad():
            return sum(
                float(
                    (g.render(c, background=background).color - torch.from_numpy(im)).abs().mean()
                )
                for c, im in zip(dst_cams, targets, strict=True)
            )

    g = at(p["means"].detach())
    disp, moved = _lift_pass(
        g, sources, src_cams, dst_cams, targets, neighbours, weights, background
    )
    current = moved_by(g, disp, moved, fallback)
    best = error(current) if passes > 1 else 0.0
    for _ in range(1, passes):
        g = at(current)
        disp, moved = _lift_pass(
            g, None, dst_cams, dst_cams, targets, neighbours, weights, background
        )
        refined = moved_by(g, disp, moved, current)
        err = error(refined)
        if err >= best:  # the renders are not good enough to measure the residual motion
            break
        current, best = refined, err
    return current


def _lift_pass(g, sources, src_cams, dst_cams, targets, neighbours, weights, background):
    """One lifting of the flow from `sources` (None: renders of `g`) to `targets`."""
    from motion4d.flow import estimate_flow, occlusion_mask

    flows, depths = [], []
    with torch.no_grad():
        for c, cam in enumerate(src_cams):
            out = g.render(cam, background=background)
            src = out.color.clamp(0, 1).numpy() if sources is None else sources[c]
            fw = estimate_flow(src, targets[c])
            bw = estimate_flow(targets[c], src)
            fw[occlusion_mask(fw, bw)] = np.nan
            depth = out.depth.numpy().astype(np.float64)
            depth[out.alpha.numpy() < 0.5] = np.nan
            flows.append(fw)
            depths.append(depth)
    means = g.params["means"].detach().numpy().astype(np.float64)
    sigma = torch.exp(g.params["scales"]).max(dim=1).values.numpy().astype(np.float64)
    disp, seen = lift_flow(
        means, src_cams, dst_cams, np.stack(flows), depths=np.stack(depths), depth_tol=3 * sigma
    )
    nb, w = neighbours.numpy(), weights.numpy().astype(np.float64)
    ws = w * seen[nb]
    total = ws.sum(axis=1)
    fill = ~seen & (total > 0)
    disp[fill] = np.einsum("nk,nkc->nc", ws[fill], disp[nb[fill]]) / total[fill, None]
    return disp, seen | fill


class DynamicGaussians(Model4D):
    """Dynamic 3D Gaussians of [1]_: per-time centres and rotations, shared appearance.

    Parameters
    ----------
    base : Gaussians
        Scales, opacities and colours (its means and quats are those of the first time).
    means : Tensor of shape (T, N, 3)
        Centres at the training times ``meta["times"]``.
    quats : Tensor of shape (T, N, 4)
    meta : dict, optional
        See `Model4D.meta`.
    """

    model_type = "dynamic3d"
    min_times = 2

    def __init__(
        self, base: Gaussians, means: Tensor, quats: Tensor, meta: dict | None = None
    ) -> None:
        n = len(base)
        if means.ndim != 3 or means.shape[1:] != (n, 3):
            raise ValueError(f"means must have shape (T, {n}, 3); got {tuple(means.shape)}")
        if tuple(quats.shape) != (means.shape[0], n, 4):
            raise ValueError(
                f"quats must have shape ({means.shape[0]}, {n}, 4); got {tuple(quats.shape)}"
            )
        self.base = base
        self.track_means = means
        self.track_quats = quats
        self.meta = dict(meta or {})
        self.meta.setdefault("times", [float(t) for t in np.linspace(0, 1, means.shape[0])])
        if len(self.meta["times"]) != means.shape[0]:
            raise ValueError(
                f"meta times ({len(self.meta['times'])}) must match the means ({means.shape[0]})"
            )

    # -- the interface ---------------------------------------------------------------

    def _state_at(self, t: float) -> tuple[Tensor, Tensor]:
        times = self.times
        t = self.check_time(t)
        if len(times) == 1 or t <= times[0]:
            return self.track_means[0], self.track_quats[0]
        if t >= times[-1]:
            return self.track_means[-1], self.track_quats[-1]
        j = int(np.searchsorted(times, t, side="right"))
        a = float((t - times[j - 1]) / (times[j] - times[j - 1]))
        means = (1 - a) * self.track_means[j - 1] + a * self.track_means[j]
        return means, quat_nlerp(self.track_quats[j - 1], self.track_quats[j], a)

    def gaussians_at(self, t: float) -> Gaussians:
        """The Gaussians at time `t`: centres linear, rotations nlerp between training times."""
        means, quats = self._state_at(t)
        p = self.base.params
        return Gaussians(
            means.detach(),
            p["scales"].detach(),
            quats.detach(),
            p["opacities"].detach(),
            p["sh0"].detach(),
            p["shN"].detach(),
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Shared parameters (gsplat layout) plus ``track_means`` / ``track_quats``."""
        out = self.base.arrays()
        out["track_means"] = self.track_means.detach().numpy().astype(np.float32)
        out["track_quats"] = self.track_quats.detach().numpy().astype(np.float32)
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> DynamicGaussians:
        """Rebuild from `to_arrays` (ValueError when parts are missing or inconsistent)."""
        for k in ("track_means", "track_quats"):
            if k not in arrays:
                raise ValueError(f"dynamic3d model is missing {k!r}")
        base = Gaussians.from_arrays(arrays)
        f = lambda a: torch.tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
        return cls(base, f(arrays["track_means"]), f(arrays["track_quats"]), meta)

    # -- fitting ---------------------------------------------------------------------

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
        first_fraction: float = 0.4,
        neighbours: int = 20,
        rigidity_weight: float = 0.02,
        rotation_weight: float = 0.5,
        isometry_weight: float = 0.01,
        lr_means: float = 5e-3,
        lr_quats: float = 2e-3,
        lr_decay: float = 100.0,
        max_gaussians: int = 200_000,
        motion_init: str = "flow",
        rotation_init: str = "neighbours",
    ) -> DynamicGaussians:
        """Fit to a `motion4d.fourd.data.SceneData` with two or more times.

        Parameters
        ----------
        scene : SceneData
        iters : int, default 2000
            Total steps: `first_fraction` of them fit the first time (static 3DGS with
            densification), the rest are shared equally by the later times.
        seed : int, default 0
        callback : callable, optional
            ``callback(step, {"loss", "psnr", "num"})`` (steps counted over all times).
        init : str, default "auto"
            Start points of the first time (`motion4d.fourd.initialization.initial_points`;
            with one camera per time, those of the whole sequence,
            `motion4d.fourd.initialization.sequence_points`).
        num_init : int, default 20000
        first_fraction : float, default 0.4
        neighbours : int, default 20
            k of the neighbour graph ([1]_ uses 20).
        rigidity_weight, rotation_weight, isometry_weight : float
            Prior weights, distances per pixel (see the module docstring).
        lr_means, lr_quats : float, default 5e-3, 2e-3
            Adam rates of the later times (centres: times the scene extent, decayed
            `lr_decay` times over each time's steps). Higher than [1]_'s because
            consecutive training times here are far apart (a few frames, not 30 fps
            video).
        lr_decay : float, default 100
            Ratio of the first to the last centre rate within each later time (1: a
            constant rate, as in the authors' release of [1]_, which has no schedule).
        max_gaussians : int, default 200000
        motion_init : {"flow", "velocity"}, default "flow"
            Start of each later time's centres: the previous centres moved by the
            optical flow of the cameras, lifted to 3D (module docstring; constant velocity
            where no camera sees a centre or its neighbours), or [1]_'s constant
            velocity alone (the second time then starts from the first).
        rotation_init : {"neighbours", "velocity"}, default "neighbours"
            Start of each later time's rotations with ``motion_init="flow"``: each
            Gaussian's previous rotation turned by the rigid motion of its neighbours
            between the previous and the flow-started centres (`neighbour_rotations`),
            or [1]_'s constant velocity (the second time then starts unrotated).
        """
        check_choice(motion_init, ("flow", "velocity"), "motion_init")
        check_choice(rotation_init, ("neighbours", "velocity"), "rotation_init")
        times = scene.unique_times
        cls.check_scene(scene)
        if not 0 < first_fraction < 1:
            raise ValueError(f"first_fraction must be in (0, 1); got {first_fraction}")
        if not (np.isfinite(lr_decay) and lr_decay >= 1):
            raise ValueError(f"lr_decay must be a finite number >= 1; got {lr_decay}")
        n_first = max(int(first_fraction * iters), 1)
        per_time = max((int(iters) - n_first) // (len(times) - 1), 1)
        scene, seq_source = sequence_points(scene, method=init, num=num_init, rng=seed)
        first = scene.at_time(times[0])
        start = initial_points(first, method=init, num=num_init, rng=seed)
        base = Gaussians.from_points(start.points, start.colors, rng=seed)
        cfg0 = static_fit_config(
            n_first, background=scene.background, seed=seed, max_gaussians=max_gaussians
        )
        res = fit_static(first.images, first.cameras, base, config=cfg0, callback=callback)
        base = res.gaussians
        m0 = base.params["means"].detach()
        q0 = quat_unit(base.params["quats"].detach())
        nb, w = neighbour_graph(m0.numpy(), neighbours)
        rho = _pixel_size(m0.numpy().astype(np.float64), scene.cameras)
        extent = scene_extent(scene.cameras)
        bg = torch.tensor(scene.background, dtype=torch.float32)
        colors_fixed = {k: base.params[k].detach() for k in ("scales", "opacities", "sh0", "shN")}
        means_t, quats_t = [m0], [q0]
        losses = list(res.losses)
        offset = n_first
        for k in range(1, len(times)):
            if k == 1:
                m_init, q_init = m0.clone(), q0.clone()
            else:
                m_init = 2 * means_t[-1] - means_t[-2]
                q_init = quat_unit(
                    quat_multiply(
                        quat_multiply(quats_t[-1], quat_conjugate(quats_t[-2])), quats_t[-1]
                    )
                )
            view = scene.at_time(times[k])
            if motion_init == "flow":
                prev = Gaussians(
                    means_t[-1],
                    colors_fixed["scales"],
                    quats_t[-1],
                    colors_fixed["opacities"],
                    colors_fixed["sh0"],
                    colors_fixed["shN"],
                )
                m_init = _flow_start(prev, scene.at_time(times[k - 1]), view, m_init, nb, w, bg)
                if rotation_init == "neighbours":
                    q_rel = neighbour_rotations(means_t[-1], m_init, nb, w)
                    q_init = quat_unit(quat_multiply(q_rel, quats_t[-1]))
            targets = torch.from_numpy(view.images)
            params = {
                "means": m_init.clone().requires_grad_(True),
                "quats": q_init.clone().requires_grad_(True),
            }
            prev_m, prev_q = means_t[-1], quats_t[-1]

            def render_view(i: int, params=params, view=view, targets=targets):
                g = Gaussians(
                    params["means"],
                    colors_fixed["scales"],
                    params["quats"],
                    colors_fixed["opacities"],
                    colors_fixed["sh0"],
                    colors_fixed["shN"],
                )
                return g.render(view.cameras[i], background=bg), targets[i]

            def priors(step: int, params=params, prev_m=prev_m, prev_q=prev_q):
                rig, rot, iso = rigidity_losses(
                    params["means"], params["quats"], prev_m, prev_q, m0, nb, w
                )
                return (
                    rigidity_weight * rig / rho
                    + rotation_weight * rot
                    + isometry_weight * iso / rho
                )

            cfg = FitConfig(
                iters=per_time,
                lr_means=lr_means,
                lr_means_final=lr_means / lr_decay,
                background=scene.background,
                densify=None,
                seed=seed + k,
            )
            groups = [
                {"params": [params["means"]], "lr": lr_means * extent, "name": "means"},
                {"params": [params["quats"]], "lr": lr_quats, "name": "quats"},
            ]

            def shifted(step, info, offset=offset):
                if callback is not None:
                    callback(offset + step, info)

            losses += run_fit(
                params,
                groups,
                len(view.images),
                render_view,
                cfg,
                extent=extent,
                extra_loss=priors,
                callback=shifted,
            )
            offset += per_time
            means_t.append(params["means"].detach())
            quats_t.append(quat_unit(params["quats"].detach()))
        meta: dict[str, Any] = {
            **scene.fit_meta(iters, times=times),
            "iters_first": n_first,
            "iters_per_time": per_time,
            "init": start.source if seq_source is None else f"sequence {seq_source}",
            "pixel_size": rho,
            "weights": [rigidity_weight, rotation_weight, isometry_weight],
            "final_loss": losses[-1],
        }
        return cls(base, torch.stack(means_t), torch.stack(quats_t), meta)


MODELS.register(
    "dynamic3d",
    DynamicGaussians,
    summary="Dynamic 3D Gaussians (Luiten et al. 2024): per-time centres, rigidity priors",
)
