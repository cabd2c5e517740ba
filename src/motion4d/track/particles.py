"""Dense long-range point trajectories in the manner of Sand and Teller's particle video.

A particle video [1]_ covers the whole frame with point trajectories
("particles") propagated along dense optical flow. Frame by frame:

1. *Propagation.* Forward flow ``w_f`` (frame t to t+1) and backward flow
   ``w_b`` are estimated with a registered method of `motion4d.flow`; each
   particle moves to ``x + w_f(x)`` (bilinear sampling).
2. *Occlusion.* A particle ends where the flows are inconsistent,
   ``|w_f(x) + w_b(x')|^2 > alpha1 (|w_f(x)|^2 + |w_b(x')|^2) + alpha2`` with
   ``x' = x + w_f(x)`` (the forward-backward test of Sundaram et al. [2]_),
   or where it leaves the frame.
3. *Linking and optimisation.* Particles are linked by a Delaunay
   triangulation. Each link (i, j) carries the weight
   ``l_ij = exp(-D_ij / (2 sigma_l^2))`` of the mean squared difference
   ``D_ij`` of the two particles' recent velocities, so that links across
   motion boundaries have little weight. The new velocities ``v`` minimise the
   quadratic energy ``sum_i |v_i - w_f(x_i)|^2 + smoothness sum_ij l_ij
   |v_i - v_j|^2`` (flow data term plus Sand and Teller's distortion term on
   relative motion), solved by Jacobi iterations.
4. *Pruning.* A particle whose weighted distortion ``sum_j l_ij |v_i - v_j|^2 /
   sum_j l_ij`` exceeds `max_distortion` disagrees with every neighbour it is
   linked to; its trajectory ends.
5. *Image data term.* Each particle's position is then refined by translation
   Lucas-Kanade of its small window of the previous frame (with a brightness
   offset estimated jointly), started at the optimised prediction
   (refinements that move it more than `refine_max_shift` from the prediction
   are discarded).
6. *Insertion.* The frame is divided into ``spacing x spacing`` cells; every cell
   without a particle receives one at its most textured pixel (largest
   Shi-Tomasi response above `min_texture`), so the video stays densely covered
   and new trajectories start where regions appear.

Differences from [1]_: only the forward sweep is run (the tracker is
streaming; particles are not extended backwards in time), the flow and image
terms are applied one after the other rather than in one joint energy, and the
optimisation is over the latest frame only.

References
----------
.. [1] P. Sand and S. Teller, "Particle Video: Long-Range Motion Estimation using
   Point Trajectories", CVPR 2006 (and IJCV 80(1), 2008).
.. [2] N. Sundaram, T. Brox and K. Keutzer, "Dense Point Trajectories by
   GPU-Accelerated Large Displacement Optical Flow", ECCV 2010.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from motion4d._validate import check_flow, check_int
from motion4d.track._common import StreamingTracker, feed_frames, resolve_params
from motion4d.types import Tracks

__all__ = ["ParticleParams", "ParticleTracker", "track_particles"]


@dataclass(frozen=True)
class ParticleParams:
    """Options of the particle tracker (see the module docstring).

    Parameters
    ----------
    flow_method : str or None, default None
        Key of `motion4d.flow.METHODS`; None uses the registry's default.
    flow_options : dict or None, default None
        Keyword options of the flow method.
    spacing : int, default 4
        Side of the cells that each hold at least one particle (pixels).
    min_texture : float, default 1e-5
        Smallest Shi-Tomasi response (minimum eigenvalue of the 3 x 3 structure
        matrix, intensities in [0, 1]) at which a particle is inserted.
    fb_alpha1 : float, default 0.01
        Relative tolerance of the forward-backward test.
    fb_alpha2 : float, default 0.5
        Absolute tolerance of the forward-backward test (pixels squared).
    smoothness : float, default 0.5
        Weight of the distortion term; 0 propagates by the flow alone.
    link_sigma : float, default 0.5
        Scale sigma_l (pixels per frame) of the link weights.
    history : int, default 5
        Frames of velocity history over which link weights are computed.
    num_smooth_iter : int, default 10
        Jacobi iterations of the optimisation.
    max_distortion : float, default 1.0
        Pruning threshold on the weighted distortion (pixels squared).
    refine_window : int, default 7
        Odd side of the window of the image data term: each particle's new
        position is refined by translation Lucas-Kanade of this window of the
        previous frame, started at the flow's prediction; 0 disables it.
    refine_max_shift : float, default 1.0
        A refinement that moves a particle farther than this from the flow's
        prediction (pixels) is discarded and the prediction kept.
    """

    flow_method: str | None = None
    flow_options: dict | None = None
    spacing: int = 4
    min_texture: float = 1e-5
    fb_alpha1: float = 0.01
    fb_alpha2: float = 0.5
    smoothness: float = 0.5
    link_sigma: float = 0.5
    history: int = 5
    num_smooth_iter: int = 10
    max_distortion: float = 1.0
    refine_window: int = 7
    refine_max_shift: float = 1.0

    def __post_init__(self) -> None:
        for name in ("spacing", "history"):
            check_int(getattr(self, name), name, minimum=1)
        if int(self.refine_window) != self.refine_window or (
            self.refine_window and (self.refine_window < 3 or self.refine_window % 2 == 0)
        ):
            raise ValueError(
                f"refine_window must be 0 or an odd integer >= 3; got {self.refine_window!r}"
            )
        if not self.refine_max_shift > 0:
            raise ValueError(f"refine_max_shift must be > 0; got {self.refine_max_shift!r}")
        check_int(self.num_smooth_iter, "num_smooth_iter", minimum=0)
        for name in ("min_texture", "fb_alpha1", "fb_alpha2", "smoothness", "max_distortion"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0; got {v!r}")
        if not self.link_sigma > 0:
            raise ValueError(f"link_sigma must be > 0; got {self.link_sigma!r}")
        if self.flow_method is not None:
            from motion4d.flow import METHODS

            METHODS.resolve(self.flow_method)


def _bilinear(field: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Sample an (H, W, C) field at (N, 2) sub-pixel (x, y), border replicated."""
    h, w = field.shape[:2]
    x = np.clip(pts[:, 0], 0.0, w - 1.0)
    y = np.clip(pts[:, 1], 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), max(w - 2, 0))
    y0 = np.minimum(np.floor(y).astype(np.int64), max(h - 2, 0))
    ax = (x - x0)[:, None]
    ay = (y - y0)[:, None]
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    top = (1 - ax) * field[y0, x0] + ax * field[y0, x1]
    bot = (1 - ax) * field[y1, x0] + ax * field[y1, x1]
    return (1 - ay) * top + ay * bot


def _delaunay_edges(pts: np.ndarray) -> np.ndarray:
    """Unique (i, j), i < j, edges of the Delaunay triangulation of `pts`."""
    from scipy.spatial import Delaunay, QhullError

    if len(pts) < 3:
        return np.zeros((0, 2), np.int64)
    try:
        tri = Delaunay(pts)
    except QhullError:
        return np.zeros((0, 2), np.int64)
    s = tri.simplices
    e = np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [0, 2]]])
    e.sort(axis=1)
    return np.unique(e, axis=0).astype(np.int64)


class ParticleTracker(StreamingTracker):
    """Streaming particle-video tracker: call `update` with each frame, then `tracks`.

    Parameters
    ----------
    params : ParticleParams, optional
    **options
        Individual `ParticleParams` fields.

    Attributes
    ----------
    num_frames : int
    lost_counts : dict of str to int
        Particles ended by each cause ("occlusion", "left frame", "distortion").

    Examples
    --------
    >>> from motion4d.synth import make_layered_sequence
    >>> seq = make_layered_sequence(height=48, width=64, num_frames=3)
    >>> tracker = ParticleTracker(spacing=8, flow_method="lucas-kanade")
    >>> for frame in seq.frames:
    ...     ids, points = tracker.update(frame)
    >>> tracker.tracks().num_frames
    3
    """

    def __init__(self, params: ParticleParams | None = None, **options: object) -> None:
        super().__init__()
        p = resolve_params(params, ParticleParams, options, "particle")
        self.params = p
        self.lost_counts = {"occlusion": 0, "left frame": 0, "distortion": 0}
        self._prev: np.ndarray | None = None
        self._ids = np.zeros(0, np.int64)
        self._pos = np.zeros((0, 2), np.float64)
        self._vel = np.zeros((0, p.history, 2), np.float64)  # newest last, NaN = unknown

    def update(
        self,
        frame: np.ndarray,
        *,
        forward: np.ndarray | None = None,
        backward: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Propagate the particles into `frame`, prune them and fill the gaps.

        Parameters
        ----------
        frame : ndarray of shape (H, W) or (H, W, 3)
            The next frame (uint8 or float in [0, 1]).
        forward, backward : ndarray of shape (H, W, 2), optional
            Flows from the previous frame to `frame` and back; estimated with
            `flow_method` when not given (both or neither).

        Returns
        -------
        ids : ndarray of shape (M,), int64
            Trajectory index of each particle in `frame`.
        points : ndarray of shape (M, 2), float64
        """
        img = self._check_next(frame)
        if (forward is None) != (backward is None):
            raise ValueError("give both forward and backward flows, or neither")
        if self._prev is not None:
            if forward is None:
                fw, bw = self._flows(self._prev, img)
            else:
                fw = check_flow(forward, "forward", shape=img.shape)
                bw = check_flow(backward, "backward", shape=img.shape)
            self._propagate(fw, bw, img)
        self._insert(img)
        self._prev = img
        self._record(self._ids, self._pos)
        return self._ids.copy(), self._pos.copy()

    def _flows(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from motion4d.flow import estimate_flow

        opts = dict(self.params.flow_options or {})
        fw = estimate_flow(a, b, method=self.params.flow_method, **opts)
        bw = estimate_flow(b, a, method=self.params.flow_method, **opts)
        return fw, bw

    def _keep(self, keep: np.ndarray) -> None:
        self._ids = self._ids[keep]
        self._pos = self._pos[keep]
        self._vel = self._vel[keep]

    def _propagate(self, fw: np.ndarray, bw: np.ndarray, img: np.ndarray) -> None:
        p = self.params
        if len(self._ids) == 0:
            return
        h, w = self._shape
        u = _bilinear(np.nan_to_num(fw), self._pos).astype(np.float64)
        bad_flow = ~np.isfinite(_bilinear(fw, self._pos)).all(axis=1)
        dst = self._pos + u
        inside = (dst[:, 0] >= 0) & (dst[:, 0] <= w - 1) & (dst[:, 1] >= 0) & (dst[:, 1] <= h - 1)
        ub = _bilinear(np.nan_to_num(bw), dst).astype(np.float64)
        lhs = np.sum((u + ub) ** 2, axis=1)
        rhs = p.fb_alpha1 * (np.sum(u * u, axis=1) + np.sum(ub * ub, axis=1)) + p.fb_alpha2
        occluded = (lhs > rhs) | bad_flow
        self.lost_counts["left frame"] += int(np.count_nonzero(~inside))
        self.lost_counts["occlusion"] += int(np.count_nonzero(inside & occluded))
        keep = inside & ~occluded
        self._keep(keep)
        u = u[keep]
        if len(self._ids) == 0:
            return
        v = u
        edges = _delaunay_edges(self._pos + u)
        if len(edges) and (p.smoothness > 0 or p.max_distortion > 0):
            weights = self._link_weights(edges, u)
            if p.smoothness > 0 and p.num_smooth_iter:
                v = self._smooth(u, edges, weights)
            if np.isfinite(p.max_distortion):
                dist = self._distortion(v, edges, weights)
                bad = dist > p.max_distortion
                self.lost_counts["distortion"] += int(np.count_nonzero(bad))
                keep = ~bad
                self._keep(keep)
                v = v[keep]
        if p.refine_window and len(v):
            v = self._refine(img, v)
        self._pos = self._pos + v
        self._vel = np.concatenate([self._vel[:, 1:], v[:, None]], axis=1)
        # the optimised velocity can push a particle just outside the frame
        inside = (self._pos[:, 0] >= 0) & (self._pos[:, 0] <= w - 1)
        inside &= (self._pos[:, 1] >= 0) & (self._pos[:, 1] <= h - 1)
        if not inside.all():
            self.lost_counts["left frame"] += int(np.count_nonzero(~inside))
            self._keep(inside)

    def _refine(self, img: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Image data term: translation LK of each particle's window, from the flow's guess."""
        from motion4d.track import _klt_kernels as kern
        from motion4d.track.klt import ImagePyramid

        prev = ImagePyramid(np.ascontiguousarray(self._prev), 1, 3)
        cur = ImagePyramid(np.ascontiguousarray(img), 1, 3)
        pts = np.ascontiguousarray(self._pos)
        out = np.empty_like(pts)
        status = np.empty(len(pts), np.int8)
        eig = np.empty(len(pts))
        kern.track_translation(
            prev.image,
            cur.image,
            prev.offsets,
            prev.heights,
            prev.widths,
            self.params.refine_window // 2,
            10,
            0.01,
            1e-7,
            True,
            pts,
            np.ascontiguousarray(v),
            out,
            status,
            eig,
        )
        refined = out - pts
        ok = (status == kern.TRACKED) & (np.hypot(*(refined - v).T) <= self.params.refine_max_shift)
        return np.where(ok[:, None], refined, v)

    def _link_weights(self, edges: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``exp(-D_ij / (2 sigma^2))`` of the mean squared velocity difference over the history."""
        vel = np.concatenate([self._vel[:, 1:], u[:, None]], axis=1)
        diff = vel[edges[:, 0]] - vel[edges[:, 1]]
        sq = np.sum(diff * diff, axis=2)
        d = np.nanmean(np.where(np.isfinite(sq), sq, np.nan), axis=1) if sq.size else sq
        return np.exp(-np.nan_to_num(d, nan=0.0) / (2.0 * self.params.link_sigma**2))

    def _smooth(self, u: np.ndarray, edges: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Jacobi iterations for ``(I + a L) v = u`` with the weighted graph Laplacian L."""
        from scipy import sparse

        n = len(u)
        a = self.params.smoothness
        wmat = sparse.coo_matrix(
            (
                np.concatenate([weights, weights]),
                (
                    np.concatenate([edges[:, 0], edges[:, 1]]),
                    np.concatenate([edges[:, 1], edges[:, 0]]),
                ),
            ),
            shape=(n, n),
        ).tocsr()
        deg = np.asarray(wmat.sum(axis=1)).ravel()
        v = u.copy()
        denom = (1.0 + a * deg)[:, None]
        for _ in range(self.params.num_smooth_iter):
            v = (u + a * (wmat @ v)) / denom
        return v

    @staticmethod
    def _distortion(v: np.ndarray, edges: np.ndarray, weights: np.ndarray) -> np.ndarray:
        n = len(v)
        d = np.sum((v[edges[:, 0]] - v[edges[:, 1]]) ** 2, axis=1) * weights
        num = np.bincount(edges[:, 0], d, n) + np.bincount(edges[:, 1], d, n)
        den = np.bincount(edges[:, 0], weights, n) + np.bincount(edges[:, 1], weights, n)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = num / den
        return np.where(den > 1e-12, out, 0.0)

    def _insert(self, img: np.ndarray) -> None:
        from motion4d.track.corners import min_eigenvalue, structure_components

        p = self.params
        s = int(p.spacing)
        h, w = img.shape
        gh, gw = h // s, w // s
        if gh == 0 or gw == 0:
            return
        occupied = np.zeros((gh, gw), bool)
        if len(self._pos):
            cx = np.floor(self._pos[:, 0] / s).astype(np.int64)
            cy = np.floor(self._pos[:, 1] / s).astype(np.int64)
            ok = (cx < gw) & (cy < gh)
            occupied[cy[ok], cx[ok]] = True
        if occupied.all():
            return
        resp = min_eigenvalue(*structure_components(img, 3))[: gh * s, : gw * s]
        cells = resp.reshape(gh, s, gw, s).transpose(0, 2, 1, 3).reshape(gh, gw, s * s)
        best = np.argmax(cells, axis=2)
        strength = np.take_along_axis(cells, best[..., None], axis=2)[..., 0]
        free = ~occupied & (strength > p.min_texture)
        cy, cx = np.nonzero(free)
        k = best[cy, cx]
        xs = cx * s + k % s
        ys = cy * s + k // s
        pts = np.stack([xs, ys], axis=1).astype(np.float64)
        m = len(pts)
        if m == 0:
            return
        self._ids = np.concatenate([self._ids, self._new_ids(m)])
        self._pos = np.concatenate([self._pos, pts])
        self._vel = np.concatenate([self._vel, np.full((m, p.history, 2), np.nan)])

    def tracks(self, *, min_length: int = 2) -> Tracks:
        """Trajectories so far, keeping particles seen in at least `min_length` frames."""
        return super().tracks(min_length=min_length)


def track_particles(
    frames: Iterable[np.ndarray],
    *,
    params: ParticleParams | None = None,
    min_length: int = 2,
    **options: object,
) -> Tracks:
    """Dense particle trajectories through a sequence (one-call form of `ParticleTracker`).

    Parameters
    ----------
    frames : iterable of ndarray of shape (H, W) or (H, W, 3)
    params : ParticleParams, optional
    min_length : int, default 2
        Drop particles seen in fewer frames.
    **options
        `ParticleParams` fields.

    Returns
    -------
    Tracks

    Raises
    ------
    ValueError
        If there are fewer than two frames or the frames change size.
    """
    return feed_frames(ParticleTracker(params, **options), frames).tracks(min_length=min_length)
