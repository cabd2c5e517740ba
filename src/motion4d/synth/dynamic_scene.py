"""Synthetic dynamic scenes with exact ground truth, rendered by a numpy ray caster.

Objects are unit primitives (sphere, cube ``[-1, 1]^3``) mapped to the world by
a time-dependent affine map ``x = A(t) u + c(t)`` of their material coordinates
``u``. A rotation times fixed scales in ``A`` is a rigid motion; varying scales
and shear make a smoothly deforming (squash-and-stretch) body; composing joint
rotations gives an articulated arm. Rays are intersected analytically in each
object's local frame (the affine map preserves the ray parameter), so colour,
depth, 2D flow and 3D trajectories are exact and independent of the Gaussian
splatting code they are used to test.

Colours are a solid procedural texture of ``u`` (so textures move and deform
with the surface) times Lambertian shading under a fixed light; a textured floor
and an enclosing textured sky sphere form the static background.

The folder written by `write_dynamic_scene` follows D-NeRF [1]_:
``transforms_train.json`` / ``transforms_test.json`` (held-out views at every
time, and every view at held-out times), images ``train/v00_f000.png``, depth maps
``depth/*.npy`` (camera z, float32), flow to the next frame of the same view
``flow/*.flo`` and ``tracks3d.npz`` (``points`` (T, P, 3), ``times`` (T,),
``object_ids`` (P,), ``object_names``).

References
----------
.. [1] A. Pumarola, E. Corona, G. Pons-Moll, F. Moreno-Noguer, "D-NeRF: Neural
   Radiance Fields for Dynamic Scenes", CVPR 2021.
.. [2] T. Whitted, "An improved illumination model for shaded display",
   Communications of the ACM 23(6), 1980 (ray casting of analytic primitives).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from motion4d._validate import check_choice, check_int
from motion4d.geometry.camera import intrinsics_from_fov, look_at, project
from motion4d.geometry.rotations import axis_angle_to_matrix
from motion4d.io.atomic import atomic_dir
from motion4d.types import Camera

__all__ = [
    "SCENES",
    "DynamicScene",
    "Primitive",
    "RenderedView",
    "make_dynamic_scene",
    "render_moving_mask",
    "render_view",
    "scene_objects",
    "write_dynamic_scene",
]

Pose = Callable[[float], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Primitive:
    """A textured unit primitive placed by ``x = A(t) u + c(t)``.

    Attributes
    ----------
    name : str
    shape : {"sphere", "box", "sky"}
        ``"sky"`` is a sphere seen from inside (the background).
    pose : callable
        ``pose(t) -> (A, c)`` with A of shape (3, 3) invertible, c of shape (3,).
    color : ndarray of shape (3,)
        Base colour of the texture.
    seed : int
        Seed of the procedural texture.
    dynamic : bool
        Whether the pose changes with time (dynamic objects get 3D tracks).
    detail : float
        Contrast of a fine, high-frequency texture layer added to the smooth one
        (0: none); gives feature detectors corners to find (the SfM scenes).
    """

    name: str
    shape: str
    pose: Pose
    color: np.ndarray
    seed: int
    dynamic: bool = True
    detail: float = 0.0


def _rot(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    return axis_angle_to_matrix(np.asarray(axis, dtype=np.float64), float(angle))


def _fixed(a: np.ndarray, c: np.ndarray) -> Pose:
    return lambda t: (a, c)


def _background() -> list[Primitive]:
    floor = Primitive(
        "floor",
        "box",
        _fixed(np.diag([3.0, 3.0, 0.05]), np.array([0.0, 0.0, -0.05])),
        np.array([0.75, 0.7, 0.6]),
        11,
        dynamic=False,
    )
    sky = Primitive(
        "sky",
        "sky",
        _fixed(12.0 * np.eye(3), np.zeros(3)),
        np.array([0.55, 0.7, 0.9]),
        12,
        dynamic=False,
    )
    return [floor, sky]


def _static_objects(offset: np.ndarray) -> list[Primitive]:
    box = _fixed(
        _rot((0, 0, 1), 0.5) @ np.diag([0.3, 0.3, 0.3]), offset + np.array([-0.6, 0.3, 0.3])
    )
    ball = _fixed(0.4 * np.eye(3), offset + np.array([0.55, -0.25, 0.4]))
    egg = _fixed(
        _rot((1, 0, 0), 0.4) @ np.diag([0.2, 0.3, 0.45]), offset + np.array([0.1, 0.8, 0.45])
    )
    return [
        Primitive("box", "box", box, np.array([0.9, 0.35, 0.25]), 1, dynamic=False),
        Primitive("ball", "sphere", ball, np.array([0.25, 0.55, 0.9]), 2, dynamic=False),
        Primitive("egg", "sphere", egg, np.array([0.4, 0.85, 0.35]), 3, dynamic=False),
    ]


def _sphere_objects(offset: np.ndarray) -> list[Primitive]:
    """Three textured spheres of different sizes, floating (no floor)."""
    spheres = (
        ("left", 0.45, (-0.7, 0.35, 0.45), (0.9, 0.45, 0.3), 21),
        ("right", 0.35, (0.65, -0.3, 0.2), (0.3, 0.5, 0.9), 22),
        ("top", 0.3, (0.1, 0.5, 0.95), (0.45, 0.85, 0.4), 23),
    )
    return [
        Primitive(
            n, "sphere", _fixed(r * np.eye(3), offset + np.array(c)), np.array(col), sd, False
        )
        for n, r, c, col, sd in spheres
    ]


def _rigid_objects(offset: np.ndarray) -> list[Primitive]:
    def box(t: float) -> tuple[np.ndarray, np.ndarray]:
        rot = _rot((0.3, 0.5, 1.0), 2.0 * t)
        return rot @ np.diag([0.28, 0.2, 0.2]), offset + np.array(
            [
                -0.7 + 1.2 * t,
                0.3 * np.sin(np.pi * t),
                0.45,
            ]
        )

    def ball(t: float) -> tuple[np.ndarray, np.ndarray]:
        ang = np.pi * t
        rot = _rot((1.0, 0.0, 0.2), 3.0 * t)
        return rot @ (0.3 * np.eye(3)), offset + np.array(
            [0.6 * np.cos(ang), -0.5 + 0.4 * np.sin(ang), 0.35]
        )

    return [
        Primitive("moving_box", "box", box, np.array([0.9, 0.4, 0.2]), 4),
        Primitive("rolling_ball", "sphere", ball, np.array([0.3, 0.5, 0.95]), 5),
    ]


def _articulated_objects(offset: np.ndarray) -> list[Primitive]:
    pivot = offset + np.array([0.0, 0.0, 0.0])

    def upper(t: float) -> tuple[np.ndarray, np.ndarray]:
        r1 = _rot((0, 1, 0), 0.6 * np.sin(2 * np.pi * t))
        return r1 @ np.diag([0.12, 0.12, 0.4]), pivot + r1 @ np.array([0.0, 0.0, 0.4])

    def lower(t: float) -> tuple[np.ndarray, np.ndarray]:
        r1 = _rot((0, 1, 0), 0.6 * np.sin(2 * np.pi * t))
        joint = pivot + r1 @ [0.0, 0.0, 0.8]
        r2 = r1 @ _rot((0, 1, 0), 0.9 + 0.7 * np.sin(2 * np.pi * t + 1.0))
        return r2 @ np.diag([0.1, 0.1, 0.3]), joint + r2 @ [0.0, 0.0, 0.3]

    return [
        Primitive("arm_upper", "box", upper, np.array([0.85, 0.75, 0.2]), 6),
        Primitive("arm_lower", "box", lower, np.array([0.6, 0.3, 0.8]), 7),
    ]


def _deforming_objects(offset: np.ndarray) -> list[Primitive]:
    def blob(t: float) -> tuple[np.ndarray, np.ndarray]:
        w = 2 * np.pi * t
        scales = np.diag(
            [
                0.38 * (1 + 0.25 * np.sin(w)),
                0.38 * (1 - 0.2 * np.sin(w)),
                0.38 * (1 + 0.3 * np.cos(w)),
            ]
        )
        shear = np.eye(3)
        shear[0, 2] = 0.35 * np.sin(w)
        return _rot((0, 0, 1), 0.6 * t) @ shear @ scales, offset + np.array([0.0, 0.0, 0.5])

    return [Primitive("blob", "sphere", blob, np.array([0.95, 0.55, 0.7]), 8)]


def scene_objects(name: str) -> list[Primitive]:
    """Primitives of the named scene (see `SCENES`), background included."""
    check_choice(name, sorted(SCENES), "scene")
    z = np.zeros(3)
    groups = {
        "static": lambda: _static_objects(z),
        "spheres": lambda: _sphere_objects(z),
        "rigid": lambda: _rigid_objects(z),
        "articulated": lambda: _articulated_objects(z),
        "deforming": lambda: _deforming_objects(z),
        "mixed": lambda: (
            _rigid_objects(np.array([0.0, -0.6, 0.0]))
            + _articulated_objects(np.array([-0.5, 0.8, 0.0]))
            + _deforming_objects(np.array([0.8, 0.7, 0.0]))
        ),
    }
    if name == "sfm":
        objs = [replace(p, detail=0.8) for p in _rigid_objects(z)]
        big = replace(objs[0], name="sliding_box", pose=_scaled(objs[0].pose, 1.8), seed=9)
        return [objs[1], big] + [replace(p, detail=0.8) for p in _background()]
    background = _background()
    if name == "spheres":  # the distant textured sky only
        background = [p for p in background if p.shape == "sky"]
    return groups[name]() + background


def _scaled(pose: Pose, factor: float) -> Pose:
    """The pose with the object scaled by `factor` about its centre."""
    return lambda t: (pose(t)[0] * factor, pose(t)[1] + np.array([0.0, 0.0, 0.35 * (factor - 1)]))


#: Scene names and one-line descriptions.
SCENES = {
    "static": "three static textured objects on a floor (the static 3DGS baseline)",
    "spheres": "three static textured spheres before a distant textured sky (no floor)",
    "rigid": "a box and a ball moving and rotating rigidly",
    "articulated": "a two-part arm bending at a joint",
    "deforming": "a blob squashing, stretching and shearing smoothly",
    "mixed": "rigid, articulated and deforming objects together",
    "sfm": "finely textured room, a large sliding box and a rolling ball (SfM with moving objects)",
}


def _texture(u: np.ndarray, prim: Primitive) -> np.ndarray:
    """Solid texture of material coordinates u (N, 3) -> RGB (N, 3) in [0, 1]."""
    rng = np.random.default_rng(prim.seed)
    freq = 2.0 if prim.shape == "sky" else 2.5
    waves = rng.normal(size=(6, 3)) * freq
    phase = rng.uniform(0, 2 * np.pi, 6)
    amp = rng.uniform(0.5, 1.0, 6)
    tint = rng.uniform(-0.25, 0.25, (6, 3))
    s = np.sin(u @ waves.T + phase) * amp  # (N, 6)
    pattern = 0.5 + 0.5 * (s.sum(1) / amp.sum())
    # checker cells offset by a quarter so that no cell boundary lies on a box face
    # (u = +-1): there floor(2 u) would flip with the last bit of the hit point
    check = (np.floor(2.0 * u + 0.5).sum(axis=1) % 2) * 0.15
    rgb = prim.color * (0.45 + 0.55 * pattern[:, None]) + s @ tint / amp.sum() - check[:, None]
    if prim.detail > 0:
        fine = rng.normal(size=(12, 3)) * (60.0 if prim.shape == "sky" else 14.0)
        fphase = rng.uniform(0, 2 * np.pi, 12)
        blobs = np.sin(u @ fine.T + fphase).sum(1) / np.sqrt(6.0)
        rgb = rgb * (1.0 + prim.detail * np.tanh(blobs)[:, None])
    return np.clip(rgb, 0.0, 1.0)


_LIGHT = np.array([0.4, -0.3, 0.87]) / np.linalg.norm([0.4, -0.3, 0.87])


def _intersect(prim: Primitive, t: float, origin: np.ndarray, dirs: np.ndarray):
    """Ray parameter s (N,) (inf on miss), local hit points (N, 3), world normals (N, 3)."""
    a_mat, c = prim.pose(t)
    a_inv = np.linalg.inv(a_mat)
    o = a_inv @ (origin - c)
    d = dirs @ a_inv.T
    n = len(dirs)
    s = np.full(n, np.inf)
    normal = np.zeros((n, 3))
    if prim.shape in ("sphere", "sky"):
        qa = np.einsum("ij,ij->i", d, d)
        qb = 2.0 * d @ o
        qc = o @ o - 1.0
        disc = qb * qb - 4 * qa * qc
        ok = disc >= 0
        root = np.sqrt(np.where(ok, disc, 0.0))
        sign = 1.0 if prim.shape == "sky" else -1.0
        cand = (-qb + sign * root) / (2 * qa)
        ok &= cand > 1e-9
        s[ok] = cand[ok]
        local = o + s[:, None] * d
        normal = np.where(ok[:, None], local, 0.0)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-1.0 - o) / d
            t2 = (1.0 - o) / d
        tlo = np.nan_to_num(np.minimum(t1, t2), nan=-np.inf)
        thi = np.nan_to_num(np.maximum(t1, t2), nan=np.inf)
        near = tlo.max(axis=1)
        far = thi.min(axis=1)
        ok = (far >= near) & (near > 1e-9)
        s[ok] = near[ok]
        axis = tlo.argmax(axis=1)
        normal[np.arange(n), axis] = -np.sign(d[np.arange(n), axis])
        normal[~ok] = 0.0
        local = o + np.where(ok, s, 0.0)[:, None] * d
    world_n = normal @ a_inv  # A^-T n, row-vector form
    norm = np.linalg.norm(world_n, axis=1, keepdims=True)
    world_n = np.where(norm > 0, world_n / np.maximum(norm, 1e-300), 0.0)
    return s, local, world_n


def _cast(objects: list[Primitive], t: float, camera: Camera, pixels: np.ndarray):
    """Cast rays through pixel positions (N, 2); return rgb, depth, object ids, local points."""
    k_inv = np.linalg.inv(camera.K)
    cam_dirs = np.column_stack([pixels, np.ones(len(pixels))]) @ k_inv.T  # camera z = 1
    dirs = cam_dirs @ camera.R  # R^T d, row form
    origin = -(camera.R.T @ camera.t)
    best = np.full(len(pixels), np.inf)
    ids = np.full(len(pixels), -1, dtype=np.int64)
    local = np.zeros((len(pixels), 3))
    normal = np.zeros((len(pixels), 3))
    for i, prim in enumerate(objects):
        s, loc, nrm = _intersect(prim, t, origin, dirs)
        closer = s < best
        best[closer] = s[closer]
        ids[closer] = i
        local[closer] = loc[closer]
        normal[closer] = nrm[closer]
    rgb = np.zeros((len(pixels), 3))
    for i, prim in enumerate(objects):
        m = ids == i
        if not m.any():
            continue
        albedo = _texture(local[m], prim)
        if prim.shape == "sky":
            rgb[m] = albedo
        else:
            lam = np.abs(normal[m] @ _LIGHT)
            rgb[m] = albedo * (0.4 + 0.6 * lam[:, None])
    return rgb, best, ids, local


@dataclass(frozen=True)
class RenderedView:
    """One rendered image with its ground truth.

    Attributes
    ----------
    file_path : str
        Path relative to the scene folder, without extension (D-NeRF style).
    camera : Camera
    time : float
    view : int
        Camera index (training views first, then held-out views).
    image : ndarray of shape (H, W, 3), float32
    depth : ndarray of shape (H, W), float32
        Camera z of the surface seen at each pixel centre.
    flow : ndarray of shape (H, W, 2), float32 or None
        Motion of that surface point to the next frame of the same view.
    """

    file_path: str
    camera: Camera
    time: float
    view: int
    image: np.ndarray
    depth: np.ndarray
    flow: np.ndarray | None = None


@dataclass(frozen=True)
class DynamicScene:
    """A rendered dynamic scene: training and test views and 3D trajectories.

    Attributes
    ----------
    name : str
    train, test : tuple of RenderedView
    track_points : ndarray of shape (T, P, 3), float64
        World positions of surface points of the moving objects at `track_times`.
    track_times : ndarray of shape (T,)
    track_objects : ndarray of shape (P,), int64
        Index into `object_names` of each tracked point.
    object_names : tuple of str
    """

    name: str
    train: tuple[RenderedView, ...]
    test: tuple[RenderedView, ...]
    track_points: np.ndarray
    track_times: np.ndarray
    track_objects: np.ndarray
    object_names: tuple[str, ...]


def render_view(
    objects: list[Primitive],
    camera: Camera,
    time: float,
    *,
    next_camera: Camera | None = None,
    next_time: float | None = None,
    samples: int = 2,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Ray-cast one image, its depth and (optionally) its flow to a later frame.

    Parameters
    ----------
    objects : list of Primitive
    camera : Camera
    time : float
    next_camera : Camera, optional
        Camera of the next frame; with `next_time` gives the flow.
    next_time : float, optional
    samples : int, default 2
        Colour is averaged over ``samples x samples`` rays per pixel (anti-aliasing);
        depth and flow use the pixel centre.

    Returns
    -------
    image : ndarray of shape (H, W, 3), float32
    depth : ndarray of shape (H, W), float32
    flow : ndarray of shape (H, W, 2), float32 or None
        Pixel (j + 0.5, i + 0.5) moves to ``(j + 0.5, i + 0.5) + flow[i, j]``;
        NaN where the point goes behind the next camera.
    """
    h, w = camera.height, camera.width
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    centres = np.column_stack([xs.ravel() + 0.5, ys.ravel() + 0.5])
    acc = np.zeros((h * w, 3))
    offs = (np.arange(samples) + 0.5) / samples - 0.5
    for oy in offs:
        for ox in offs:
            rgb, *_ = _cast(objects, time, camera, centres + np.array([ox, oy]))
            acc += rgb
    image = (acc / samples**2).reshape(h, w, 3).astype(np.float32)
    _, depth, ids, local = _cast(objects, time, camera, centres)
    flow = None
    if next_camera is not None and next_time is not None:
        world = np.zeros((h * w, 3))
        for i, prim in enumerate(objects):
            m = ids == i
            a_mat, c = prim.pose(next_time)
            world[m] = local[m] @ a_mat.T + c
        uv, _ = project(next_camera, world)
        flow = (uv - centres).reshape(h, w, 2).astype(np.float32)
    return image, depth.reshape(h, w).astype(np.float32), flow


def _rig(views: int, size: int, *, height: float, radius: float, azimuth0: float):
    k = intrinsics_from_fov(np.radians(50.0), size, size)

    def camera(v: int, t: float, orbit: float) -> Camera:
        az = azimuth0 + 2 * np.pi * v / views + orbit * t
        eye = np.array([radius * np.cos(az), radius * np.sin(az), height])
        pose = look_at(eye, np.array([0.0, 0.0, 0.35]))
        return Camera(k, pose.R, pose.t, size, size)

    return camera


def make_dynamic_scene(
    name: str = "mixed",
    *,
    views: int = 4,
    frames: int = 8,
    size: int = 128,
    test_views: int = 1,
    camera_motion: str | None = None,
    num_track_points: int = 200,
    samples: int = 2,
    test_height: float = 1.3,
    rng: int | np.random.Generator | None = 0,
) -> DynamicScene:
    """Render a named synthetic scene from several cameras over time.

    Parameters
    ----------
    name : str, default "mixed"
        One of `SCENES`.
    views : int, default 4
        Training cameras on a ring around the scene (1 gives a monocular video).
    frames : int, default 8
        Training times ``linspace(0, 1, frames)``.
    size : int, default 128
        Square image size in pixels.
    test_views : int, default 1
        Held-out cameras placed between the training ones; the test split has
        them at every training and mid-point time, and the training cameras at
        the mid-point (held-out) times.
    camera_motion : {"static", "orbit"}, optional
        "orbit" turns every camera 0.8 rad around the scene over the sequence;
        default "orbit" for a monocular video (``views == 1``), else "static".
    num_track_points : int, default 200
        Surface points per moving object in the 3D tracks.
    samples : int, default 2
        Anti-aliasing rays per pixel side.
    test_height : float, default 1.3
        Height of the held-out cameras (the training ring is at 1.6, radius 3.6,
        50-degree field of view, aimed at (0, 0, 0.35)). Lower than the ring, the
        held-out views see the top of the sky a little higher than any training
        view does (the top ~7 % of a frame at the default); 1.6 makes them pure
        azimuth interpolations.
    rng : int, Generator or None, default 0
        Seed of the tracked point sampling.

    Returns
    -------
    DynamicScene
    """
    objects = scene_objects(name)
    for arg, val, lo in (
        ("views", views, 1),
        ("frames", frames, 1),
        ("size", size, 8),
        ("test_views", test_views, 0),
        ("samples", samples, 1),
        ("num_track_points", num_track_points, 0),
    ):
        check_int(val, arg, minimum=lo)
    motion = camera_motion or ("orbit" if views == 1 else "static")
    if motion not in ("static", "orbit"):
        raise ValueError(f"camera_motion must be 'static' or 'orbit'; got {camera_motion!r}")
    orbit = 0.8 if motion == "orbit" else 0.0
    train_cam = _rig(views, size, height=1.6, radius=3.6, azimuth0=-0.5)
    if not np.isfinite(test_height):
        raise ValueError(f"test_height must be finite; got {test_height!r}")
    test_cam = _rig(
        max(test_views, 1),
        size,
        height=float(test_height),
        radius=3.6,
        azimuth0=-0.5 + np.pi / max(views, 2),
    )
    times = np.linspace(0.0, 1.0, frames) if frames > 1 else np.zeros(1)
    mids = (times[:-1] + times[1:]) / 2 if frames > 1 else np.zeros(0)

    def seq(cam, v, ts, split, prefix):
        out = []
        for f, t in enumerate(ts):
            nxt = f + 1 < len(ts)
            c = cam(v, t, orbit)
            img, depth, flow = render_view(
                objects,
                c,
                float(t),
                next_camera=cam(v, ts[f + 1], orbit) if nxt else None,
                next_time=float(ts[f + 1]) if nxt else None,
                samples=samples,
            )
            out.append(
                RenderedView(
                    f"./{split}/{prefix}{v:02d}_f{f:03d}", c, float(t), v, img, depth, flow
                )
            )
        return out

    train = [fr for v in range(views) for fr in seq(train_cam, v, times, "train", "v")]
    all_times = np.sort(np.concatenate([times, mids]))
    test = [fr for v in range(test_views) for fr in seq(test_cam, v, all_times, "test", "hv")]
    if len(mids):
        test += [fr for v in range(views) for fr in seq(train_cam, v, mids, "test", "v")]
    test = [
        RenderedView(
            fr.file_path,
            fr.camera,
            fr.time,
            fr.view + (views if "/hv" in fr.file_path else 0),
            fr.image,
            fr.depth,
            fr.flow,
        )
        for fr in test
    ]
    gen = np.random.default_rng(rng)
    moving = [i for i, p in enumerate(objects) if p.dynamic]
    pts, obj_ids = [], []
    for i in moving:
        u = _surface_samples(objects[i].shape, num_track_points, gen)
        pts.append(np.stack([u @ objects[i].pose(t)[0].T + objects[i].pose(t)[1] for t in times]))
        obj_ids.append(np.full(num_track_points, i))
    track = np.concatenate(pts, axis=1) if pts else np.zeros((len(times), 0, 3))
    ids = np.concatenate(obj_ids) if obj_ids else np.zeros(0, dtype=np.int64)
    return DynamicScene(
        name,
        tuple(train),
        tuple(test),
        track,
        times,
        ids.astype(np.int64),
        tuple(p.name for p in objects),
    )


def _surface_samples(shape: str, n: int, gen: np.random.Generator) -> np.ndarray:
    if shape == "sphere":
        u = gen.normal(size=(n, 3))
        return u / np.linalg.norm(u, axis=1, keepdims=True)
    u = gen.uniform(-1, 1, (n, 3))
    axis = gen.integers(0, 3, n)
    u[np.arange(n), axis] = gen.choice([-1.0, 1.0], n)
    return u


def write_dynamic_scene(path: str | os.PathLike[str], scene: DynamicScene) -> Path:
    """Write a `DynamicScene` as a D-NeRF folder; all or nothing.

    Everything is written to a temporary folder beside `path` that is renamed to
    `path` at the end, so an interrupted run leaves no partial scene.

    Parameters
    ----------
    path : path-like
        Output folder; must not exist or be empty.
    scene : DynamicScene

    Returns
    -------
    Path
        The folder.
    """
    from motion4d.io.flo import write_flo
    from motion4d.io.image import write_image
    from motion4d.io.scene import write_transforms

    with atomic_dir(path) as tmp:
        for split, views in (("train", scene.train), ("test", scene.test)):
            entries = []
            for fr in views:
                rel = fr.file_path[2:]
                (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
                write_image(tmp / f"{rel}.png", fr.image)
                (tmp / "depth" / rel).parent.mkdir(parents=True, exist_ok=True)
                np.save(tmp / "depth" / f"{rel}.npy", fr.depth)
                entry = {
                    "file_path": fr.file_path,
                    "camera": fr.camera,
                    "time": fr.time,
                    "view": fr.view,
                    "depth_file_path": f"./depth/{rel}.npy",
                }
                if fr.flow is not None:
                    (tmp / "flow" / rel).parent.mkdir(parents=True, exist_ok=True)
                    write_flo(tmp / "flow" / f"{rel}.flo", fr.flow)
                    entry["flow_file_path"] = f"./flow/{rel}.flo"
                entries.append(entry)
            write_transforms(
                tmp / f"transforms_{split}.json", entries, views[0].camera, scene=scene.name
            ) if views else None
        np.savez(
            tmp / "tracks3d.npz",
            points=scene.track_points,
            times=scene.track_times,
            object_ids=scene.track_objects,
            object_names=np.array(scene.object_names),
        )
    return Path(path)


def render_moving_mask(objects: list[Primitive], camera: Camera, time: float) -> np.ndarray:
    """Exact mask of the pixels (centres) that see a moving (``dynamic``) object.

    Parameters
    ----------
    objects : list of Primitive
    camera : Camera
    time : float

    Returns
    -------
    ndarray of shape (H, W), bool
    """
    h, w = camera.height, camera.width
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    centres = np.column_stack([xs.ravel() + 0.5, ys.ravel() + 0.5])
    _, _, ids, _ = _cast(objects, time, camera, centres)
    dynamic = np.array([p.dynamic for p in objects] + [False])
    return dynamic[np.where(ids >= 0, ids, len(objects))].reshape(h, w)
