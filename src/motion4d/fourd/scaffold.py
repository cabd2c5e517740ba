"""The ``scaffold`` model: 4D motion scaffolds (MoSca, Lei et al. [1]_).

A scaffold is a graph of M nodes, each with an SE(3) trajectory (a rotation and a
position per training time) and a radius. Nodes are lifted from 2D tracks
(`motion4d.track.track_klt` on each camera's frames) with the scene's depth, split into
a moving and a static group (`moving_tracks`: MoSca reconstructs the static background
apart) and chosen in each group by `select_nodes` (MoSca's curve resampling, most-seen
tracks first); edges join each node to the k nodes of its group of smallest *curve
distance* ``max_t |p_t^m - p_t^n|`` ([1]_, section 3.1). The positions a node was not
seen at are completed from its neighbours (`MotionScaffold.complete`, MoSca's
geometric stage) and its initial rotations are the local rigid fits
(`motion4d.geometry.motion_fields.fit_rigid`) of its neighbours' trajectories.

Gaussians live in the frame of a reference time (the time whose depth they were lifted
from), are attached to the nearest node of their group there (a Gaussian's group is that
of the nearest track seen at that time) and are carried to any time t by dual-quaternion
blending ([2]_) of the motions ``Q_t^m (Q_ref^m)^-1`` of the attached node and its
curve-distance neighbours (as MoSca's release blends a node's topology neighbours), with
weights ``exp(-d^2 / (2 r_m^2))`` ([1]_, eq. 3). Times between training times
interpolate the node poses (positions linear, rotations nlerp).

Fitting optimises Gaussians and node trajectories together with the photometric loss,
a depth loss (rendered vs. the scene's depth, relative to the median depth) and a track
loss (each node, projected into the camera that tracked it, stays on its 2D track, in
pixels), plus the scaffold regularisers of [1]_ (section 3.3): as-rigid-as-possible
over the edges between consecutive times (edge lengths and the neighbours' offsets in
the node's frame), and velocity and acceleration of the node positions. Works from one
camera (monocular video); needs depth maps (MoSca uses a monocular depth estimator;
scenes without depth raise ValueError).

References
----------
.. [1] J. Lei, Y. Weng, A. Harley, L. Guibas, K. Daniilidis, "MoSca: Dynamic Gaussian
   Fusion from Casual Videos via 4D Motion Scaffolds", arXiv:2405.17421, 2024.
.. [2] L. Kavan, S. Collins, J. Zara, C. O'Sullivan, "Geometric skinning with
   approximate dual quaternion blending", ACM Transactions on Graphics 27(4), 2008.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import Tensor

from motion4d.fourd.densify import DensifyStrategy
from motion4d.fourd.fitting import FitConfig, Progress, gaussian_param_groups, run_fit, scene_extent
from motion4d.fourd.gaussians import PARAM_NAMES, Gaussians
from motion4d.fourd.initialization import initial_points
from motion4d.fourd.model import MODELS, Model4D
from motion4d.fourd.projection import quat_to_rotmat
from motion4d.fourd.quaternion_ops import (
    dq_apply,
    dq_blend,
    dq_from_rt,
    dq_multiply,
    quat_conjugate,
    quat_multiply,
    quat_nlerp,
    quat_unit,
)

__all__ = [
    "MotionScaffold",
    "ScaffoldModel",
    "curve_distance_edges",
    "curve_distances",
    "lift_tracks",
    "moving_tracks",
    "select_nodes",
]


def lift_tracks(
    scene, *, max_corners: int = 300, min_fraction: float = 0.5, max_depth_jump: float = 0.1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """3D trajectories of KLT tracks of every camera, lifted with the scene's depth.

    A track whose depth changes by more than `max_depth_jump` (relative) between two
    consecutive sightings has crossed an occlusion boundary (the window slid from one
    surface onto another, e.g. the background onto an object passing in front): only
    its longest run of sightings without such a jump is kept as seen. Tracks seen (with
    finite depth) in at least `min_fraction` of the times are kept; their
    3D positions at the other times are interpolated linearly in time (held constant
    beyond the first and last sighting), and their 2D positions there are NaN, so the
    track loss only sees what was tracked.

    Parameters
    ----------
    scene : SceneData
        With `depths` and camera indices (`views`); a camera whose images do not cover
        every time is skipped.
    max_corners : int, default 300
        Corners tracked per camera.
    min_fraction : float, default 0.5
    max_depth_jump : float, default 0.1

    Returns
    -------
    points : ndarray of shape (T, P, 3)
        World positions at the scene's unique times.
    pixels : ndarray of shape (T, P, 2)
        The 2D track positions (pixel centres at +0.5), NaN where not tracked.
    views : ndarray of shape (P,), int
        The image index of the first frame of the camera that tracked each point.
    """
    from motion4d.geometry.camera import backproject
    from motion4d.track import track_klt

    if scene.depths is None:
        raise ValueError("scaffold needs depth maps in the scene (none found)")
    times = scene.unique_times
    out_pts, out_px, out_v = [], [], []
    views = scene.views if (scene.views >= 0).all() else np.zeros(len(scene.times), int)
    h, w = scene.height, scene.width
    for v in np.unique(views):
        sel = np.nonzero(views == v)[0]
        sel = sel[np.argsort(scene.times[sel])]
        if len(sel) != len(times) or not np.allclose(scene.times[sel], times):
            continue
        # dense, weak corners re-detected every frame: small images of smooth textures
        # give the default detector (7 px apart, every 5 frames) a few dozen tracks
        tracks = track_klt(
            scene.images[sel],
            max_features=max_corners,
            min_distance=3.0,
            quality_level=0.001,
            detect_interval=1,
        )
        # KLT positions are array indices; the camera model puts pixel centres at +0.5
        px = tracks.points.astype(np.float64) + 0.5
        seen = np.isfinite(px).all(axis=2)
        pts = np.full((*px.shape[:2], 3), np.nan)
        depth = np.full(px.shape[:2], np.nan)
        for k, i in enumerate(sel):
            uv = np.where(seen[k, :, None], px[k], 0.5)
            col = np.clip(np.floor(uv[:, 0]).astype(int), 0, w - 1)
            row = np.clip(np.floor(uv[:, 1]).astype(int), 0, h - 1)
            z = scene.depths[i][row, col].astype(np.float64)
            seen[k] &= np.isfinite(z) & (z > 0)
            lifted = backproject(scene.cameras[i], uv, np.where(seen[k], z, 1.0))
            pts[k, seen[k]] = lifted[seen[k]]
            depth[k, seen[k]] = z[seen[k]]
        seen = _longest_smooth_run(depth, seen, max_depth_jump)
        keep = seen.sum(axis=0) >= max(2, int(np.ceil(min_fraction * len(times))))
        if not keep.any():
            continue
        pts, seen, px = pts[:, keep], seen[:, keep], px[:, keep]
        for n in np.nonzero(~seen.all(axis=0))[0]:
            ok = seen[:, n]
            for c in range(3):
                pts[:, n, c] = np.interp(times, times[ok], pts[ok, n, c])
        px[~seen] = np.nan
        out_pts.append(pts)
        out_px.append(px)
        out_v.append(np.full(pts.shape[1], int(sel[0])))
    if not out_pts or sum(p.shape[1] for p in out_pts) < 4:
        raise ValueError("scaffold found fewer than 4 tracks with depth in half the times")
    return np.concatenate(out_pts, 1), np.concatenate(out_px, 1), np.concatenate(out_v)


def _longest_smooth_run(depth: np.ndarray, seen: np.ndarray, max_jump: float) -> np.ndarray:
    """`seen` (T, P) cut to each track's longest run of sightings without a depth jump."""
    out = np.zeros_like(seen)
    for n in range(seen.shape[1]):
        at = np.flatnonzero(seen[:, n])
        if not at.size:
            continue
        z = depth[at, n]
        jump = np.abs(np.diff(z)) > max_jump * np.minimum(z[1:], z[:-1])
        run = np.concatenate([[0], np.cumsum(jump)])
        out[at[run == np.bincount(run).argmax()], n] = True
    return out


def curve_distances(trajectories: np.ndarray) -> np.ndarray:
    """Curve distance ``max_t |p_t^m - p_t^n|`` between every pair of trajectories ([1]_, 3.1).

    Parameters
    ----------
    trajectories : ndarray of shape (T, M, 3)

    Returns
    -------
    ndarray of shape (M, M)
    """
    p = np.asarray(trajectories, dtype=np.float64)
    m = p.shape[1]
    dist = np.zeros((m, m))
    for t in range(len(p)):
        dist = np.maximum(dist, np.linalg.norm(p[t][:, None] - p[t][None], axis=-1))
    return dist


def curve_distance_edges(
    trajectories: np.ndarray, k: int, groups: np.ndarray | None = None
) -> np.ndarray:
    """The k nearest nodes of each node by curve distance ``max_t |p_t^m - p_t^n|``.

    Parameters
    ----------
    trajectories : ndarray of shape (T, M, 3)
    k : int
    groups : ndarray of shape (M,), optional
        Node groups; edges stay inside a group (MoSca's release breaks the topology
        between groups), and a node of a group with fewer than k + 1 nodes repeats
        itself in the missing slots (zero offset: no ARAP term, its own skinning weight).

    Returns
    -------
    ndarray of shape (M, k), int64
    """
    dist = curve_distances(trajectories)
    m = dist.shape[0]
    k = int(min(k, m - 1))
    if k < 1:
        raise ValueError(f"need at least 2 nodes; got {m}")
    if groups is not None:
        g = np.asarray(groups)
        dist[g[:, None] != g[None]] = np.inf
    np.fill_diagonal(dist, np.inf)
    nb = np.argsort(dist, axis=1, kind="stable")[:, :k]
    far = ~np.isfinite(np.take_along_axis(dist, nb, axis=1))
    return np.where(far, np.arange(m)[:, None], nb).astype(np.int64)


def _fixed_sequences(scene, depth_tol: float) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(first image, depths by time (T, H, W), background depth) of each fixed camera.

    A pixel's background is the farthest surface it shows, where it shows it (within
    `depth_tol`) at half the times or more, else NaN (no static surface there: an
    object that always covers the pixel, or nothing, a non-finite depth counting as
    infinitely far).
    """
    cams = scene.views if (scene.views >= 0).all() else np.zeros(len(scene.times), int)
    out = []
    for v in np.unique(cams):
        imgs = np.flatnonzero(cams == v)
        imgs = imgs[np.argsort(scene.times[imgs])]
        cam = scene.cameras[int(imgs[0])]
        if len(imgs) != len(scene.unique_times) or not all(
            np.allclose(scene.cameras[i].R, cam.R) and np.allclose(scene.cameras[i].t, cam.t)
            for i in imgs
        ):
            continue
        d = np.where(np.isfinite(scene.depths[imgs]), scene.depths[imgs], np.inf)
        far = d.max(axis=0)
        with np.errstate(invalid="ignore"):
            there = (np.abs(d - far) <= depth_tol * far).sum(axis=0)
        out.append(
            (int(imgs[0]), d, np.where(np.isfinite(far) & (2 * there >= len(d)), far, np.nan))
        )
    return out


def moving_tracks(
    points: np.ndarray,
    pixels: np.ndarray,
    views: np.ndarray,
    scene,
    *,
    min_pixels: float = 1.0,
    depth_tol: float = 0.01,
) -> np.ndarray:
    """Which lifted tracks follow moving surfaces.

    MoSca ([1]_, 3.1) builds the scaffold on the dynamic part of the scene and fits the
    static background apart; here the static tracks keep a few nodes of a group of their
    own (`curve_distance_edges`) so that background Gaussians blend only static nodes.
    A track moves when its 3D path (over its sightings) spans more than `min_pixels`
    in the camera that tracked it (world distance times focal length over depth: the noise of
    KLT and of the depth sampled at the tracked pixel, whatever the scene's units), and
    it is not on the static background: a track seen by a fixed camera whose depth at
    most of its sightings is, within `depth_tol`, the farthest depth that pixel shows,
    shown there at half the times or more, follows an appearance change on a static
    surface (a shadow cast by a moving object, which KLT follows as readily as
    texture), since a moving object is in front of the background wherever it passes.

    Parameters
    ----------
    points, pixels, views
        As returned by `lift_tracks`.
    scene : SceneData
    min_pixels : float, default 1.0
    depth_tol : float, default 0.01
        Relative depth difference that still counts as the same surface.

    Returns
    -------
    ndarray of shape (P,), bool
    """
    seen = np.isfinite(pixels).all(axis=2)
    pts = np.where(seen[..., None], points, np.nan)
    med = np.nanmedian(pts, axis=0)
    with np.errstate(invalid="ignore"):  # the path's diameter: the largest distance
        move = np.nanmax(np.linalg.norm(pts[:, None] - pts[None], axis=3), axis=(0, 1))
    scale = np.empty(len(views))
    for v in np.unique(views):
        cam = scene.cameras[int(v)]
        mine = views == v
        depth = (med[mine] @ cam.R.T + cam.t)[:, 2]
        scale[mine] = cam.K[0, 0] / np.maximum(depth, 1e-9)
    on_background = np.zeros((len(views), 2))  # sightings on the farthest surface, all
    for first, d, far in _fixed_sequences(scene, depth_tol):
        mine = np.flatnonzero(views == first)
        for k in range(len(d)):
            ok = mine[seen[k, mine]]
            col = np.clip(np.floor(pixels[k, ok, 0]).astype(int), 0, scene.width - 1)
            row = np.clip(np.floor(pixels[k, ok, 1]).astype(int), 0, scene.height - 1)
            back = far[row, col]
            with np.errstate(invalid="ignore"):
                same = np.isfinite(back) & (np.abs(d[k, row, col] - back) <= depth_tol * back)
            on_background[ok] += np.column_stack([same, np.ones(len(ok))])
    static_surface = on_background[:, 0] > 0.5 * np.maximum(on_background[:, 1], 1)
    return (move * scale > min_pixels) & ~static_surface


def select_nodes(trajectories: np.ndarray, seen: np.ndarray, num: int) -> np.ndarray:
    """Indices of at most `num` tracks spread by curve distance, the most seen first.

    MoSca's release resamples its curves greedily in order of visibility, keeping a
    curve when its curve distance to every kept one exceeds a margin; the margin here
    is the smallest (bisected) that keeps at most `num` curves, so the nodes are
    spread along the trajectories and badly observed (interpolated) tracks, which
    farthest-point sampling would favour as outliers, come last.

    Parameters
    ----------
    trajectories : ndarray of shape (T, P, 3)
    seen : ndarray of shape (T, P), bool
    num : int

    Returns
    -------
    ndarray of shape (M,), int64, sorted
    """
    dist = curve_distances(trajectories)
    order = np.argsort(-seen.sum(axis=0), kind="stable")

    def greedy(margin: float) -> list[int]:
        kept: list[int] = []
        for i in order:
            if not kept or dist[i, kept].min() > margin:
                kept.append(int(i))
        return kept

    lo, hi = 0.0, float(dist.max())
    best = greedy(lo)
    if len(best) > num:
        best = greedy(hi)
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            got = greedy(mid)
            if len(got) <= num:
                hi, best = mid, got
            else:
                lo = mid
    return np.sort(np.asarray(best, dtype=np.int64))


class MotionScaffold:
    """Node trajectories: ``quats`` (T, M, 4), ``trans`` (T, M, 3), ``radius`` (M,)."""

    def __init__(self, quats: Tensor, trans: Tensor, radius: Tensor, edges: Tensor) -> None:
        t, m = trans.shape[:2]
        if tuple(quats.shape) != (t, m, 4) or tuple(radius.shape) != (m,):
            raise ValueError(f"scaffold shapes disagree: {quats.shape}, {trans.shape}")
        self.quats, self.trans, self.radius, self.edges = quats, trans, radius, edges

    def pose_at(self, times: np.ndarray, t: float) -> tuple[Tensor, Tensor]:
        """Node rotations (M, 4) and positions (M, 3) at any time (interpolated)."""
        if len(times) == 1 or t <= times[0]:
            return self.quats[0], self.trans[0]
        if t >= times[-1]:
            return self.quats[-1], self.trans[-1]
        j = int(np.searchsorted(times, t, side="right"))
        a = float((t - times[j - 1]) / (times[j] - times[j - 1]))
        trans = (1 - a) * self.trans[j - 1] + a * self.trans[j]
        return quat_nlerp(self.quats[j - 1], self.quats[j], a), trans

    def regularisers(self) -> tuple[Tensor, Tensor, Tensor]:
        """ARAP over the edges between consecutive times, velocity, acceleration."""
        p, q = self.trans, quat_unit(self.quats)
        nb = self.edges
        off = p[:, nb] - p[:, :, None]  # (T, M, k, 3)
        length = torch.linalg.vector_norm(off, dim=-1)
        rot = quat_to_rotmat(q)  # (T, M, 3, 3)
        local = torch.einsum("tmji,tmkj->tmki", rot, off)  # R^T offsets: node frame
        arap = (length[1:] - length[:-1]).abs().mean() + torch.linalg.vector_norm(
            local[1:] - local[:-1], dim=-1
        ).mean()
        zero = p.sum() * 0
        vel = torch.linalg.vector_norm(p[1:] - p[:-1], dim=-1).mean() if len(p) > 1 else zero
        acc = (
            torch.linalg.vector_norm(p[2:] - 2 * p[1:-1] + p[:-2], dim=-1).mean()
            if len(p) > 2
            else zero
        )
        return arap, vel, acc

    def complete(
        self,
        seen: np.ndarray,
        *,
        steps: int = 300,
        lr: float = 1e-2,
        arap_weight: float = 1.0,
        velocity_weight: float = 0.01,
        acceleration_weight: float = 0.1,
    ) -> None:
        """Fill in the unobserved node positions from the observed ones (in place).

        MoSca's geometric stage ([1]_, 3.2): with the positions of the times a node was
        seen held fixed, Adam minimises the as-rigid-as-possible, velocity and
        acceleration terms of `regularisers` over the other positions and all the
        rotations, so that a node's unseen times follow its neighbours' motion instead
        of the linear interpolation (or constant hold) it starts from.

        Parameters
        ----------
        seen : ndarray of shape (T, M), bool
        steps : int, default 300
        lr : float, default 1e-2
            Initial Adam rate (positions: times the spread of the node positions),
            decayed exponentially to 1 % of it.
        arap_weight, velocity_weight, acceleration_weight : float
            Weights of the three terms (those of `ScaffoldModel.fit`).
        """
        free = torch.from_numpy(~np.asarray(seen, dtype=bool))[..., None].float()
        if not bool(free.any()) or steps < 1:
            return
        with torch.no_grad():
            spread = float((self.trans - self.trans.mean(dim=(0, 1))).norm(dim=-1).max())
        trans = self.trans.detach().clone().requires_grad_(True)
        quats = self.quats.detach().clone().requires_grad_(True)
        work = MotionScaffold(quats, trans, self.radius, self.edges)
        opt = torch.optim.Adam(
            [{"params": [trans], "lr": lr * max(spread, 1e-6)}, {"params": [quats], "lr": lr}]
        )
        sched = torch.optim.lr_scheduler.ExponentialLR(opt, 0.01 ** (1.0 / int(steps)))
        for _ in range(int(steps)):
            arap, vel, acc = work.regularisers()
            loss = arap_weight * arap + velocity_weight * vel + acceleration_weight * acc
            opt.zero_grad(set_to_none=True)
            loss.backward()
            trans.grad.mul_(free)
            opt.step()
            sched.step()
        with torch.no_grad():
            self.trans.copy_(trans)
            self.quats.copy_(quats)


def _attach(trans, ref_index, means, node_group=None, group=None) -> np.ndarray:
    """Nearest node of each Gaussian at its reference time, within its group if given."""
    from scipy.spatial import cKDTree

    pos = trans.detach().numpy()
    m = means.detach().numpy()
    out = np.zeros(len(m), dtype=np.int64)
    ng = np.zeros(pos.shape[1], int) if node_group is None else np.asarray(node_group)
    g = np.zeros(len(m), int) if group is None else np.asarray(group)
    for r in np.unique(ref_index):
        for c in np.unique(g):
            sel = (ref_index == r) & (g == c)
            nodes = np.flatnonzero(ng == c)
            if not nodes.size:  # a group without nodes: any node
                nodes = np.arange(pos.shape[1])
            out[sel] = nodes[cKDTree(pos[r, nodes]).query(m[sel])[1]]
    return out


def _skin_nodes(attach: np.ndarray, edges: Tensor, k: int) -> Tensor:
    """The attached node and its first k - 1 curve-distance neighbours ([1]_ release)."""
    att = torch.from_numpy(np.asarray(attach, dtype=np.int64))
    return torch.cat([att[:, None], edges[att][:, : max(int(k) - 1, 0)]], dim=1)


class ScaffoldModel(Model4D):
    """Gaussians deformed by a motion scaffold ([1]_).

    Parameters
    ----------
    gaussians : Gaussians
        In their reference frames.
    ref_index : ndarray of shape (N,), int
        Training-time index of each Gaussian's reference frame.
    scaffold : MotionScaffold
    meta : dict, optional
        See `Model4D.meta`; ``skin_k`` is the number of blended nodes.
    attach : ndarray of shape (N,), int, optional
        The node each Gaussian is attached to (it blends that node and its first
        ``skin_k - 1`` curve-distance neighbours); default the nearest node at its
        reference time.
    """

    model_type = "scaffold"
    min_times = 2

    def __init__(self, gaussians, ref_index, scaffold, meta=None, attach=None) -> None:
        self.gaussians = gaussians
        self.ref_index = np.asarray(ref_index, dtype=np.int64)
        self.scaffold = scaffold
        self.meta = dict(meta or {})
        if self.ref_index.shape != (len(gaussians),):
            raise ValueError("ref_index must have one entry per Gaussian")
        if attach is None:
            attach = _attach(scaffold.trans, self.ref_index, gaussians.params["means"])
        self.attach = np.asarray(attach, dtype=np.int64)
        if self.attach.shape != (len(gaussians),):
            raise ValueError("attach must have one entry per Gaussian")
        if self.attach.size and (
            self.attach.min() < 0 or self.attach.max() >= len(scaffold.radius)
        ):
            raise ValueError("scaffold model attach is out of range")
        self._skin = None

    def _deform(self, params: dict[str, Tensor], ref_index: np.ndarray, t: float, skin):
        times = self.times
        sc = self.scaffold
        q_t, p_t = sc.pose_at(times, t)
        ref = torch.from_numpy(ref_index)
        q_ref = sc.quats[ref[:, None], skin]  # (N, K, 4)
        p_ref = sc.trans[ref[:, None], skin]
        dq_t = dq_from_rt(q_t[skin], p_t[skin])
        dq_ref = dq_from_rt(q_ref, p_ref)
        # the inverse of a unit dual quaternion conjugates both parts
        dq_ref_inv = torch.cat(
            [quat_conjugate(dq_ref[..., :4]), quat_conjugate(dq_ref[..., 4:])], -1
        )
        rel = dq_multiply(dq_t, dq_ref_inv)
        d2 = ((params["means"][:, None] - p_ref) ** 2).sum(-1)
        r = sc.radius[skin]
        w = torch.exp(-0.5 * d2 / (r * r)) + 1e-8
        w = w / w.sum(dim=1, keepdim=True)
        q, tr = dq_blend(rel, w)
        means = dq_apply(q, tr, params["means"])
        quats = quat_multiply(q, quat_unit(params["quats"]))
        return Gaussians(
            means, params["scales"], quats, params["opacities"], params["sh0"], params["shN"]
        )

    def gaussians_at(self, t: float) -> Gaussians:
        """The Gaussians deformed to time `t`."""
        t = self.check_time(t)
        if self._skin is None:
            k = int(self.meta.get("skin_k", 8))
            self._skin = _skin_nodes(self.attach, self.scaffold.edges, k)
        with torch.no_grad():
            return self._deform(self.gaussians.params, self.ref_index, t, self._skin).detach()

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Gaussians (gsplat layout), ``ref_index``, ``attach`` and the ``node_*`` arrays."""
        out = self.gaussians.arrays()
        sc = self.scaffold
        out.update(
            ref_index=self.ref_index,
            attach=self.attach,
            node_quats=sc.quats.detach().numpy().astype(np.float32),
            node_trans=sc.trans.detach().numpy().astype(np.float32),
            node_radius=sc.radius.detach().numpy().astype(np.float32),
            node_edges=sc.edges.numpy(),
        )
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> ScaffoldModel:
        """Rebuild from `to_arrays` (ValueError when parts are missing or inconsistent)."""
        names = ("ref_index", "node_quats", "node_trans", "node_radius", "node_edges")
        missing = [k for k in names if k not in arrays]
        if missing:
            raise ValueError(f"scaffold model is missing {', '.join(missing)}")
        f = lambda a: torch.tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
        sc = MotionScaffold(
            f(arrays["node_quats"]),
            f(arrays["node_trans"]),
            f(arrays["node_radius"]),
            torch.tensor(np.asarray(arrays["node_edges"]), dtype=torch.long),
        )
        ref = np.asarray(arrays["ref_index"])
        if ref.size and (ref.min() < 0 or ref.max() >= sc.trans.shape[0]):
            raise ValueError("scaffold model ref_index is out of range")
        attach = arrays.get("attach")  # models written before attach: nearest node
        return cls(Gaussians.from_arrays(arrays), ref, sc, meta, attach)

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
        num_nodes: int = 150,
        edges: int = 8,
        skin_k: int = 8,
        depth_weight: float = 0.1,
        track_weight: float = 0.01,
        arap_weight: float = 1.0,
        velocity_weight: float = 0.01,
        acceleration_weight: float = 0.1,
        lr_nodes: float = 1e-3,
        max_gaussians: int = 200_000,
    ) -> ScaffoldModel:
        """Fit to a `motion4d.fourd.data.SceneData` with depth maps and >= 2 times.

        Parameters
        ----------
        scene : SceneData
        iters, seed, callback, init, num_init, max_gaussians
            As for the other models (start points per training time, as `gauss4d`).
        num_nodes : int, default 150
            Scaffold nodes, chosen from the lifted tracks by `select_nodes`: three
            quarters for the moving tracks (`moving_tracks`), the rest (and what the
            moving ones leave) for the static ones, each set a group of its own. The
            static nodes start at their median sighting at every time (MoSca fits
            the static background as static Gaussians); they are optimised like the
            others, so that a moving track taken for a static one can still move.
        edges : int, default 8
            Curve-distance neighbours per node (ARAP), inside its group.
        skin_k : int, default 8
            Nodes blended per Gaussian: the node it is attached to (the nearest of
            its group at its reference time; a Gaussian's group is that of the
            nearest track seen at that time) and its first ``skin_k - 1``
            neighbours, as MoSca's release blends a node's topology neighbours.
        depth_weight, track_weight : float, default 0.1, 0.01
            Depth loss (relative to the median depth) and track loss (pixels).
        arap_weight, velocity_weight, acceleration_weight : float
            Scaffold regularisers (scene units).
        lr_nodes : float, default 1e-3
            Adam rate of node positions (times the scene extent) and rotations.
        """
        from scipy.spatial import cKDTree

        from motion4d.geometry.motion_fields import fit_rigid
        from motion4d.geometry.rotations import matrix_to_quat

        times = scene.unique_times
        cls.check_scene(scene)
        tracks, track_px, track_cam = lift_tracks(scene)
        track_seen = np.isfinite(track_px).all(axis=2)
        moving = moving_tracks(tracks, track_px, track_cam, scene)
        n_static = min(int((~moving).sum()), num_nodes // 4 if moving.any() else num_nodes)
        n_dyn = min(int(moving.sum()), num_nodes - n_static)
        n_static = min(int((~moving).sum()), num_nodes - n_dyn)
        sel = np.concatenate(
            [
                np.flatnonzero(mask)[select_nodes(tracks[:, mask], track_seen[:, mask], n)]
                for mask, n in ((moving, n_dyn), (~moving, n_static))
                if n > 0
            ]
        )
        node_group = moving[sel].astype(np.int64)
        traj, pixels, track_views = tracks[:, sel], track_px[:, sel], track_cam[sel]
        still = node_group == 0  # a static node stays at its median sighting
        seen_pos = np.where(track_seen[:, sel, None], traj, np.nan)[:, still]
        traj[:, still] = np.nanmedian(seen_pos, axis=0)[None]
        nb = curve_distance_edges(traj, edges, node_group)
        group = np.concatenate([np.arange(len(sel))[:, None], nb], axis=1)
        src = np.broadcast_to(traj[0][group], (len(times), *group.shape, 3))
        rot, _ = fit_rigid(src, traj[:, group])
        d_nn = np.linalg.norm(traj[:, nb[:, 0]] - traj, axis=2).max(axis=0)
        radius = np.empty(len(sel))
        for c in np.unique(node_group):  # twice the median node spacing of each group
            mine = node_group == c
            ok = d_nn[mine & (d_nn > 0)]
            ok = ok if ok.size else d_nn[d_nn > 0]
            radius[mine] = 2.0 * max(float(np.median(ok)) if ok.size else 0.0, 1e-6)
        f = lambda a: torch.tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
        scaffold = MotionScaffold(
            f(matrix_to_quat(rot)).requires_grad_(True),
            f(traj).requires_grad_(True),
            f(radius),
            torch.from_numpy(nb),
        )
        scaffold.complete(
            np.isfinite(pixels).all(axis=2),
            arap_weight=arap_weight,
            velocity_weight=velocity_weight,
            acceleration_weight=acceleration_weight,
        )
        pts, cols, refs, kinds = [], [], [], []
        for k, t in enumerate(times):
            got = initial_points(
                scene.at_time(t), method=init, num=max(num_init // len(times), 2), rng=seed + k
            )
            pts.append(got.points)
            cols.append(got.colors)
            refs.append(np.full(len(got.points), k, dtype=np.float32))
            # a start point is moving when the nearest track seen at its time is
            near = cKDTree(tracks[k, track_seen[k]]).query(got.points)[1]
            kinds.append(moving[track_seen[k]][near].astype(np.float32))
        g = Gaussians.from_points(np.concatenate(pts), np.concatenate(cols), rng=seed)
        params = dict(g.params)
        for k in PARAM_NAMES:
            params[k] = params[k].detach().clone().requires_grad_(True)
        params["ref_time"] = torch.from_numpy(np.concatenate(refs))
        params["group"] = torch.from_numpy(np.concatenate(kinds))
        extent = scene_extent(scene.cameras)
        stop = int(0.6 * iters)
        cfg = FitConfig(
            iters=iters,
            seed=seed,
            background=scene.background,
            densify=DensifyStrategy(
                start=min(100, stop), stop=stop, every=100, max_gaussians=max_gaussians
            ),
        )
        groups = [
            *gaussian_param_groups(params, cfg, extent),
            {"params": [scaffold.trans], "lr": lr_nodes * extent, "name": "node_trans"},
            {"params": [scaffold.quats], "lr": lr_nodes, "name": "node_quats"},
        ]
        zeros = np.zeros(len(g), dtype=np.int64)
        model = cls(g, zeros, scaffold, {"times": list(map(float, times))}, zeros)
        bg = torch.tensor(scene.background, dtype=torch.float32)
        targets = torch.from_numpy(scene.images)
        depths = torch.from_numpy(scene.depths)
        median_depth = float(np.median(scene.depths[np.isfinite(scene.depths)]))
        tindex = {float(t): k for k, t in enumerate(times)}
        cache: dict[str, Any] = {}
        px_t = torch.from_numpy(pixels).float()

        def attach(step: int = -1) -> None:
            """(Re-)attach every Gaussian: at the start and after each densification."""
            cache["ref"] = params["ref_time"].numpy().astype(np.int64)
            kind = params["group"].numpy().astype(np.int64)
            cache["attach"] = _attach(
                scaffold.trans, cache["ref"], params["means"], node_group, kind
            )
            cache["skin"] = _skin_nodes(cache["attach"], scaffold.edges, skin_k)

        attach()

        def render_view(i: int):
            ti = float(scene.times[i])
            gs = model._deform(params, cache["ref"], ti, cache["skin"])
            out = gs.render(scene.cameras[i], background=bg)
            cache["out"], cache["i"] = out, i
            return out, targets[i]

        def extra(step: int):
            out, i = cache["out"], cache["i"]
            d = depths[i]
            ok = torch.isfinite(d) & (out.alpha.detach() > 0.5)
            loss = depth_weight * (out.depth - torch.nan_to_num(d))[ok].abs().mean() / median_depth
            arap, vel, acc = scaffold.regularisers()
            loss = loss + arap_weight * arap + velocity_weight * vel + acceleration_weight * acc
            # track loss: nodes tracked by this image's camera stay on their 2D tracks
            k = tindex[float(scene.times[i])]
            mine = torch.from_numpy(track_views == _sequence_id(scene, i))
            mine &= torch.isfinite(px_t[k]).all(dim=1)
            if bool(mine.any()):
                cam = scene.cameras[i]
                x = scaffold.trans[k][mine] @ f(cam.R).T + f(cam.t)
                uv = (x[:, :2] / x[:, 2:].clamp_min(1e-6)) @ f(cam.K[:2, :2]).T + f(cam.K[:2, 2])
                loss = (
                    loss
                    + track_weight * torch.linalg.vector_norm(uv - px_t[k][mine], dim=-1).mean()
                )
            return loss

        losses = run_fit(
            params,
            groups,
            len(scene.images),
            render_view,
            cfg,
            extent=extent,
            extra_loss=extra,
            callback=callback,
            on_densify=attach,
        )
        g = Gaussians(*(params[k].detach() for k in PARAM_NAMES))
        scaffold = MotionScaffold(
            scaffold.quats.detach(), scaffold.trans.detach(), scaffold.radius, scaffold.edges
        )
        meta: dict[str, Any] = {
            **scene.fit_meta(iters, times=times),
            "num_nodes": len(sel),
            "skin_k": int(skin_k),
            "final_loss": losses[-1],
        }
        return cls(g, cache["ref"], scaffold, meta, cache["attach"])


def _sequence_id(scene, i: int) -> int:
    """The id `lift_tracks` gives the camera of image i: its first image's index."""
    views = scene.views if (scene.views >= 0).all() else np.zeros(len(scene.times), int)
    sel = np.nonzero(views == views[i])[0]
    return int(sel[np.argsort(scene.times[sel])][0])


MODELS.register(
    "scaffold",
    ScaffoldModel,
    summary="motion scaffold (MoSca, Lei et al. 2024): DQB of SE(3) node trajectories",
)
