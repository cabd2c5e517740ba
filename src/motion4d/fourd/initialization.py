"""Start points of a Gaussian fit: what the scene offers, best first ([1]_, section 5).

3DGS starts from the sparse SfM points of the capture; a start uniform in a box leaves
the fit to carve the scene out of haze, which a short CPU budget does not afford (and
the background, far from the cameras, is the first casualty). `initial_points` takes,
in this order:

1. ``points``: the point cloud shipped with the scene (COLMAP ``points3D``, a PLY next
   to ``transforms.json`` as nerfstudio does, Panoptic's ``init_pt_cld.npz``);
2. ``depth``: pixels of the training views' depth maps, back-projected;
3. ``triangulate`` and ``stereo``: SIFT features matched between training views taken at the same
   time, kept when they satisfy the epipolar constraint of the *known* cameras
   (Sampson distance, [2]_ 11.4.3), triangulated linearly ([2]_ 12.2,
   `motion4d.geometry.triangulate_dlt`) and kept when in front of both cameras, with
   small reprojection error and enough parallax; and plane-sweep stereo between
   neighbouring views (`stereo_points`), which also matches the weakly textured
   surfaces where SIFT finds few features on small images; coloured from the images;
4. ``frustum``: random points inside the cameras' common view (drawn along rays of the
   training cameras and kept when most training cameras see them), never uniform in a
   box.

``auto`` takes the first that applies and tops sparse triangulated points up with
common-view points, so that untextured or distant regions have Gaussians too.

References
----------
.. [1] B. Kerbl, G. Kopanas, T. Leimkuehler, G. Drettakis, "3D Gaussian Splatting
   for Real-Time Radiance Field Rendering", ACM Transactions on Graphics 42(4), 2023.
.. [2] R. Hartley, A. Zisserman, "Multiple View Geometry in Computer Vision", 2nd
   ed., Cambridge University Press, 2004.
.. [3] R. T. Collins, "A space-sweep approach to true multi-image matching", CVPR 1996.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from motion4d._registry import Registry
from motion4d.types import Camera

__all__ = [
    "INIT_METHODS",
    "InitPoints",
    "common_view_points",
    "initial_points",
    "points_from_depth",
    "sequence_points",
    "stereo_points",
    "triangulate_views",
]

INIT_METHODS: Registry = Registry("initialisation")


@dataclass(frozen=True)
class InitPoints:
    """Coloured start points and where they came from."""

    points: np.ndarray
    colors: np.ndarray
    source: str


def points_from_depth(
    cameras: Sequence[Camera],
    depths: Sequence[np.ndarray],
    images: Sequence[np.ndarray],
    *,
    per_view: int,
    rng: int | np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Coloured world points back-projected from random pixels of depth maps.

    Parameters
    ----------
    cameras : sequence of Camera
    depths : sequence of ndarray of shape (H, W)
        Camera-frame z per pixel.
    images : sequence of ndarray of shape (H, W, 3)
    per_view : int
        Pixels drawn (without replacement) per view.
    rng : int, Generator or None

    Returns
    -------
    points : ndarray of shape (N, 3), float64
    colors : ndarray of shape (N, 3)
    """
    from motion4d.geometry.camera import backproject

    gen = np.random.default_rng(rng)
    pts, cols = [], []
    for cam, depth, img in zip(cameras, depths, images, strict=True):
        h, w = depth.shape
        idx = gen.choice(h * w, min(per_view, h * w), replace=False)
        z = depth.ravel()[idx]
        ok = np.isfinite(z) & (z > 0)
        uv = np.column_stack([idx % w + 0.5, idx // w + 0.5])[ok]
        pts.append(backproject(cam, uv, z[ok].astype(np.float64)))
        cols.append(img.reshape(-1, 3)[idx][ok])
    return np.concatenate(pts), np.concatenate(cols)


def _centres(cameras: Sequence[Camera]) -> np.ndarray:
    return np.array([-(c.R.T @ c.t) for c in cameras])


def _look_point(cameras: Sequence[Camera]) -> np.ndarray:
    """Least-squares point nearest to every optical axis (the cameras' common target)."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for c in cameras:
        d = c.R[2]  # optical axis in world coordinates
        m = np.eye(3) - np.outer(d, d)
        a += m
        b += m @ (-(c.R.T @ c.t))
    if np.linalg.cond(a) > 1e8:  # parallel axes: a point in front of the mean camera
        cen = _centres(cameras)
        return cen.mean(0) + np.mean([c.R[2] for c in cameras], axis=0)
    return np.linalg.solve(a, b)


def _in_view(cameras: Sequence[Camera], pts: np.ndarray) -> np.ndarray:
    """(V, N) whether each camera sees each point (in front, inside the image)."""
    out = np.zeros((len(cameras), len(pts)), bool)
    for i, c in enumerate(cameras):
        x = pts @ c.R.T + c.t
        z = x[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (x @ c.K.T)[:, :2] / z[:, None]
        out[i] = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < c.width)
        out[i] &= (uv[:, 1] >= 0) & (uv[:, 1] < c.height)
    return out


def common_view_points(
    cameras: Sequence[Camera],
    images: Sequence[np.ndarray],
    num: int,
    *,
    min_fraction: float = 0.5,
    depth_range: tuple[float, float] = (0.2, 3.0),
    rng: int | np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Random points inside the cameras' common view, coloured by the image they came from.

    Rays through random pixels of random training cameras, at a depth drawn log-uniform
    in `depth_range` times the camera's distance to the cameras' common target (the
    point nearest to all optical axes); a point is kept when at least `min_fraction` of
    the cameras see it (one camera: all points are kept).

    Returns
    -------
    points : ndarray of shape (num, 3)
    colors : ndarray of shape (num, 3)
    """
    gen = np.random.default_rng(rng)
    cams = list(cameras)
    target = _look_point(cams)
    need = max(1, int(np.ceil(min_fraction * len(cams)))) if len(cams) > 1 else 1
    pts_out, col_out, have = [], [], 0
    for _ in range(50):
        m = 4 * num
        vi = gen.integers(0, len(cams), m)
        pts = np.empty((m, 3))
        cols = np.empty((m, 3))
        for v in np.unique(vi):
            sel = np.nonzero(vi == v)[0]
            c = cams[v]
            u = gen.uniform(0, c.width, len(sel))
            w = gen.uniform(0, c.height, len(sel))
            dist = np.linalg.norm(-(c.R.T @ c.t) - target)
            z = dist * np.exp(gen.uniform(*np.log(depth_range), len(sel)))
            rays = np.column_stack([u, w, np.ones(len(sel))]) @ np.linalg.inv(c.K).T
            pts[sel] = (rays * z[:, None] - c.t) @ c.R
            img = images[v]
            cols[sel] = img[
                np.minimum(w.astype(int), c.height - 1), np.minimum(u.astype(int), c.width - 1)
            ]
        ok = _in_view(cams, pts).sum(0) >= need
        pts_out.append(pts[ok])
        col_out.append(cols[ok])
        have += int(ok.sum())
        if have >= num:
            break
    pts = np.concatenate(pts_out)[:num]
    if len(pts) < 2:
        raise ValueError("the training cameras share no common view to initialise from")
    return pts, np.concatenate(col_out)[:num]


def _fundamental(c0: Camera, c1: Camera) -> np.ndarray:
    """F with ``x1^T F x0 = 0`` for pixels of two known cameras ([2]_ 9.2.2)."""
    r = c1.R @ c0.R.T
    t = c1.t - r @ c0.t
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    return np.linalg.inv(c1.K).T @ tx @ r @ np.linalg.inv(c0.K)


def triangulate_views(
    images: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    *,
    times: Sequence[float] | None = None,
    neighbours: int = 3,
    max_features: int = 4000,
    threshold: float = 1.5,
    min_angle: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Sparse points triangulated from matched features of views with known cameras.

    Every view is matched with its `neighbours` nearest views (camera centres) taken at
    the same time; SIFT matches (ratio test, mutual) are kept when their Sampson
    distance to the known epipolar geometry is below `threshold` pixels, triangulated
    by DLT and kept when in front of both cameras, reprojecting within `threshold`
    pixels and seen under at least `min_angle` degrees of parallax.

    Returns
    -------
    points : ndarray of shape (N, 3) (N may be 0)
    colors : ndarray of shape (N, 3)
    """
    from motion4d.geometry import triangulate_dlt
    from motion4d.track.matching import detect_features, match_descriptors

    cams = list(cameras)
    ts = np.zeros(len(cams)) if times is None else np.asarray(times, float)
    feats = [detect_features(img, max_features=max_features) for img in images]
    cen = _centres(cams)
    pts_all, cols_all = [], []
    done = set()
    for i in range(len(cams)):
        same = np.nonzero(np.isclose(ts, ts[i]) & (np.arange(len(cams)) != i))[0]
        if not len(same):
            continue
        order = same[np.argsort(np.linalg.norm(cen[same] - cen[i], axis=1))][:neighbours]
        for j in order:
            if (min(i, j), max(i, j)) in done:
                continue
            done.add((min(i, j), max(i, j)))
            fi, fj = feats[i], feats[j]
            if len(fi) < 8 or len(fj) < 8:
                continue
            idx = match_descriptors(fi.descriptors, fj.descriptors, metric=fi.metric)
            if len(idx) < 8:
                continue
            # OpenCV keypoints put pixel centres at integers; motion4d at + 0.5
            x0 = fi.points[idx[:, 0]] + 0.5
            x1 = fj.points[idx[:, 1]] + 0.5
            f = _fundamental(cams[i], cams[j])
            h0 = np.column_stack([x0, np.ones(len(x0))])
            h1 = np.column_stack([x1, np.ones(len(x1))])
            fx0 = h0 @ f.T
            ftx1 = h1 @ f
            num = np.sum(h1 * fx0, axis=1) ** 2
            den = fx0[:, 0] ** 2 + fx0[:, 1] ** 2 + ftx1[:, 0] ** 2 + ftx1[:, 1] ** 2
            ok = num / np.maximum(den, 1e-12) < threshold**2
            if ok.sum() < 2:
                continue
            x0, x1 = x0[ok], x1[ok]
            pts = triangulate_dlt([cams[i], cams[j]], np.stack([x0, x1]))
            good = np.isfinite(pts).all(axis=1)
            for c, x in ((cams[i], x0), (cams[j], x1)):
                q = np.where(good[:, None], pts, 0.0) @ c.R.T + c.t
                with np.errstate(divide="ignore", invalid="ignore"):
                    uv = (q @ c.K.T)[:, :2] / q[:, 2:3]
                good &= (q[:, 2] > 0) & (np.linalg.norm(uv - x, axis=1) < threshold)
            d0 = pts - cen[i]
            d1 = pts - cen[j]
            with np.errstate(invalid="ignore"):
                cos = np.sum(d0 * d1, 1) / (np.linalg.norm(d0, axis=1) * np.linalg.norm(d1, axis=1))
            good &= cos < np.cos(np.deg2rad(min_angle))
            if not good.any():
                continue
            pts_all.append(pts[good])
            ci = [
                img[
                    np.clip(x[good, 1].astype(int), 0, c.height - 1),
                    np.clip(x[good, 0].astype(int), 0, c.width - 1),
                ]
                for img, x, c in ((images[i], x0, cams[i]), (images[j], x1, cams[j]))
            ]
            cols_all.append(0.5 * (ci[0] + ci[1]))
    if not pts_all:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(pts_all), np.concatenate(cols_all)


def stereo_points(
    images: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    *,
    times: Sequence[float] | None = None,
    num_depths: int = 128,
    depth_range: tuple[float, float] = (0.1, 6.0),
    window: int = 5,
    max_cost: float = 1e-3,
) -> tuple[np.ndarray, np.ndarray]:
    """Points from plane-sweep stereo between each view and its two nearest views.

    For each training view and each of `num_depths` fronto-parallel planes (depths
    log-spaced in `depth_range` times the camera's distance to the cameras' common
    target), the two nearest views taken at the same time are warped onto the view
    by the plane's homography ``K_j (R + t e3^T / d) K_i^-1`` (plane sweep, [3]_;
    [2]_ 13.1) and compared by the window-averaged squared colour
    difference. A pixel's depth is kept when both neighbours pick the same plane (within
    two steps) and the mean cost is below `max_cost`: textured and low-texture
    surfaces alike (where SIFT finds few features on small images), occlusions rejected
    by the disagreement. The points are the pixels lifted at their depth, coloured from
    the view.

    Returns
    -------
    points : ndarray of shape (N, 3)
    colors : ndarray of shape (N, 3)
    """
    import cv2

    cams = list(cameras)
    ts = np.zeros(len(cams)) if times is None else np.asarray(times, float)
    cen = _centres(cams)
    target = _look_point(cams)
    shift = np.array([[1.0, 0, 0.5], [0, 1, 0.5], [0, 0, 1]])  # motion4d <-> OpenCV pixels
    e3 = np.array([0.0, 0.0, 1.0])
    pts_all, cols_all = [], []
    for i, ci in enumerate(cams):
        same = np.nonzero(np.isclose(ts, ts[i]) & (np.arange(len(cams)) != i))[0]
        if len(same) < 2:
            continue
        nbrs = same[np.argsort(np.linalg.norm(cen[same] - cen[i], axis=1))][:2]
        dist = max(float(np.linalg.norm(cen[i] - target)), 1e-6)
        depths = dist * np.exp(np.linspace(*np.log(depth_range), num_depths))
        ref = np.asarray(images[i], np.float32)
        h, w = ref.shape[:2]
        kinv = np.linalg.inv(ci.K)
        best = []
        total = np.zeros((num_depths, h, w), np.float32)
        for j in nbrs:
            cj = cams[j]
            rot = cj.R @ ci.R.T
            tr = cj.t - rot @ ci.t
            src = np.asarray(images[j], np.float32)
            cost = np.empty((num_depths, h, w), np.float32)
            for k, d in enumerate(depths):
                hom = np.linalg.inv(shift) @ cj.K @ (rot + np.outer(tr, e3) / d) @ kinv @ shift
                warped = cv2.warpPerspective(
                    src,
                    hom,
                    (w, h),
                    flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                    borderMode=cv2.BORDER_CONSTANT,
                    borderValue=(-9.0, -9.0, -9.0),
                )
                err = np.minimum(((warped - ref) ** 2).sum(-1), 1.0)
                err[warped[..., 0] < -1] = 4.0  # outside the neighbour's image
                cost[k] = cv2.boxFilter(err, -1, (window, window), borderType=cv2.BORDER_REFLECT)
            best.append(cost.argmin(0))
            total += cost
        idx = total.argmin(0)
        ok = (np.abs(best[0] - best[1]) <= 2) & (total.min(0) / 2 < max_cost)
        ys, xs = np.nonzero(ok)
        if not len(ys):
            continue
        z = depths[idx[ys, xs]]
        rays = np.column_stack([xs + 0.5, ys + 0.5, np.ones(len(xs))]) @ kinv.T
        pts_all.append((rays * z[:, None] - ci.t) @ ci.R)
        cols_all.append(ref[ys, xs])
    if not pts_all:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(pts_all), np.concatenate(cols_all)


def _subsample(pts, cols, num, gen):
    if len(pts) <= num:
        return pts, cols
    idx = gen.choice(len(pts), num, replace=False)
    return pts[idx], cols[idx]


def _from_points(scene, num, gen):
    if scene.points is None:
        return None
    col = scene.colors if scene.colors is not None else np.full_like(scene.points, 0.5)
    return _subsample(scene.points, col, num, gen)


def _from_depth(scene, num, gen):
    if scene.depths is None:
        return None
    return points_from_depth(
        scene.cameras,
        scene.depths,
        scene.images,
        per_view=max(num // len(scene.cameras), 1),
        rng=gen,
    )


def _from_triangulation(scene, num, gen):
    pts, cols = triangulate_views(scene.images, scene.cameras, times=scene.times)
    if len(pts) < 2:
        return None
    return _subsample(pts, cols, num, gen)


def _from_stereo(scene, num, gen):
    pts, cols = stereo_points(scene.images, scene.cameras, times=scene.times)
    if len(pts) < 2:
        return None
    return _subsample(pts, cols, num, gen)


def _from_frustum(scene, num, gen):
    return common_view_points(scene.cameras, scene.images, num, rng=gen)


INIT_METHODS.register("points", _from_points, summary="the scene's point cloud (SfM / PLY)")
INIT_METHODS.register("depth", _from_depth, summary="back-projected depth maps")
INIT_METHODS.register(
    "triangulate", _from_triangulation, summary="SIFT matches triangulated with the known cameras"
)
INIT_METHODS.register(
    "stereo", _from_stereo, summary="plane-sweep stereo between neighbouring views"
)
INIT_METHODS.register("frustum", _from_frustum, summary="random inside the cameras' common view")


def initial_points(
    scene,
    *,
    method: str = "auto",
    num: int = 20000,
    min_triangulated: int = 500,
    rng: int | np.random.Generator | None = 0,
) -> InitPoints:
    """Start points for a scene (`motion4d.fourd.data.SceneData`).

    Parameters
    ----------
    scene : SceneData
    method : {"auto", "points", "depth", "triangulate", "stereo", "frustum"}
        "auto" (default): points, else depth, else the triangulated and stereo points
        together (see `min_triangulated`), else common-view points.
    num : int, default 20000
        Most points returned.
    min_triangulated : int, default 500
        With "auto", triangulated + stereo points are used when at least this many
        survive; they are then topped up with common-view points (a tenth of their
        number) so that regions no view pair matched start with some Gaussians.
    rng : int, Generator or None

    Returns
    -------
    InitPoints

    Raises
    ------
    ValueError
        Unknown method, or the chosen source is absent in the scene.
    """
    gen = np.random.default_rng(rng)
    if method != "auto":
        got = INIT_METHODS.get(method)(scene, num, gen)
        if got is None:
            raise ValueError(f"initialisation {method!r} needs what the scene does not have")
        return InitPoints(*got, source=method)
    for name in ("points", "depth"):
        got = INIT_METHODS.get(name)(scene, num, gen)
        if got is not None:
            return InitPoints(*got, source=name)
    parts, names = [], []
    for name, fn in (("triangulate", _from_triangulation), ("stereo", _from_stereo)):
        got = fn(scene, num, gen)
        if got is not None:
            parts.append(got)
            names.append(name)
    have = sum(len(p[0]) for p in parts)
    if have >= min_triangulated:
        pts = np.concatenate([p[0] for p in parts])
        cols = np.concatenate([p[1] for p in parts])
        pts, cols = _subsample(pts, cols, num, gen)
        extra = common_view_points(scene.cameras, scene.images, max(len(pts) // 10, 2), rng=gen)
        return InitPoints(
            np.concatenate([pts, extra[0]]),
            np.concatenate([cols, extra[1]]),
            source="+".join(names),
        )
    return InitPoints(*_from_frustum(scene, num, gen), source="frustum")


def sequence_points(
    scene, *, method: str = "auto", num: int = 20000, rng: int | np.random.Generator | None = 0
):
    """The scene, given the start points of its whole sequence when one time has too few.

    A dynamic model starts each time (or its first) from that time's images. A real
    capture with one camera per time (the D-NeRF layout, a monocular video) gives a
    single view per time: no triangulation or stereo is possible there, and ``auto``
    would fall back to random common-view points. With `method` "auto", a scene without
    shipped points or depth, and a time seen by fewer than two cameras, this returns the
    scene with ``points`` / ``colors`` set to `initial_points` of all its views taken as
    one static scene (what the static model starts from); the dynamic fit then refines
    them per time. Otherwise the scene is returned unchanged.

    Parameters
    ----------
    scene : SceneData
    method : str, default "auto"
    num : int, default 20000
    rng : int, Generator or None

    Returns
    -------
    scene : SceneData
    source : str or None
        The start's source when points were added, else None.
    """
    if method != "auto" or scene.points is not None or scene.depths is not None:
        return scene, None
    per_time = [int(np.isclose(scene.times, t).sum()) for t in scene.unique_times]
    if min(per_time) >= 2:
        return scene, None
    flat = replace(scene, times=np.zeros(len(scene.times)))
    start = initial_points(flat, method="auto", num=num, rng=rng)
    return replace(scene, points=start.points, colors=start.colors), start.source
