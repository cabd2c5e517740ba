"""The pinhole camera: projection, back-projection, distortion and camera poses.

A `motion4d.types.Camera` holds intrinsics ``K`` and world-to-camera extrinsics
``[R | t]`` in OpenCV axes (x right, y down, z forward). In the notation of
Rabaud's report (section 2.2) the projection is ``P = K [I | 0] [R d; 0 1]`` with
``d = t``, so a world point ``X`` has camera coordinates ``R X + t`` and pixel
coordinates ``K (R X + t)`` after division by depth.

References
----------
.. [1] V. Rabaud, the motion report this project follows, section 2.2 (the
   pinhole camera model).
.. [2] R. Hartley, A. Zisserman, "Multiple View Geometry in Computer Vision",
   2nd ed., Cambridge University Press, 2004, chapter 6.
.. [3] D. C. Brown, "Decentering distortion of lenses", Photogrammetric
   Engineering 32(3), 1966 (the polynomial radial model ``1 + k1 r^2 + k2 r^4``).
"""

from __future__ import annotations

import numpy as np

from motion4d._validate import check_points, check_positive
from motion4d.geometry.rotations import (
    matrix_to_quat,
    project_to_so3,
    quat_slerp,
    quat_to_matrix,
)
from motion4d.types import Camera, RigidMotion

__all__ = [
    "OPENCV_TO_OPENGL",
    "backproject",
    "camera_center",
    "camera_from_c2w",
    "camera_to_c2w",
    "denormalize_points",
    "distort_points",
    "interpolate_poses",
    "intrinsics_from_fov",
    "intrinsics_matrix",
    "look_at",
    "normalize_points",
    "opencv_to_opengl",
    "opengl_to_opencv",
    "project",
    "undistort_points",
]

#: Change of camera axes between OpenCV (x right, y down, z forward) and OpenGL /
#: nerfstudio / D-NeRF (x right, y up, z backward); it is its own inverse.
OPENCV_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics_matrix(
    fx: float, fy: float, cx: float, cy: float, *, skew: float = 0.0
) -> np.ndarray:
    """Build the intrinsics matrix ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]``.

    Parameters
    ----------
    fx, fy : float
        Focal lengths in pixels (> 0).
    cx, cy : float
        Principal point in pixels.
    skew : float, default 0.0
        Skew ``s``.

    Returns
    -------
    ndarray of shape (3, 3), float64
    """
    fx = check_positive(fx, "fx")
    fy = check_positive(fy, "fy")
    vals = np.array([cx, cy, skew], dtype=np.float64)
    if not np.isfinite(vals).all():
        raise ValueError(f"cx, cy and skew must be finite; got {cx}, {cy}, {skew}")
    return np.array([[fx, vals[2], vals[0]], [0.0, fy, vals[1]], [0.0, 0.0, 1.0]])


def intrinsics_from_fov(
    fov_x: float, width: int, height: int, *, fov_y: float | None = None
) -> np.ndarray:
    """Intrinsics of a centred pinhole from its horizontal field of view.

    This is D-NeRF's ``camera_angle_x``.

    Parameters
    ----------
    fov_x : float
        Horizontal field of view in radians, in (0, pi).
    width, height : int
        Image size in pixels.
    fov_y : float, optional
        Vertical field of view; square pixels (``fy = fx``) by default.

    Returns
    -------
    ndarray of shape (3, 3)
        ``fx = width / (2 tan(fov_x / 2))``, principal point at the image centre.
    """
    if not 0.0 < float(fov_x) < np.pi:
        raise ValueError(f"fov_x must be in (0, pi) radians; got {fov_x}")
    check_positive(width, "width")
    check_positive(height, "height")
    fx = width / (2.0 * np.tan(fov_x / 2.0))
    if fov_y is None:
        fy = fx
    else:
        if not 0.0 < float(fov_y) < np.pi:
            raise ValueError(f"fov_y must be in (0, pi) radians; got {fov_y}")
        fy = height / (2.0 * np.tan(fov_y / 2.0))
    return intrinsics_matrix(fx, fy, width / 2.0, height / 2.0)


def _check_distortion(distortion: object) -> tuple[float, float] | None:
    if distortion is None:
        return None
    d = np.asarray(distortion, dtype=np.float64).reshape(-1)
    if d.shape != (2,) or not np.isfinite(d).all():
        raise ValueError(f"distortion must be finite (k1, k2); got {distortion!r}")
    return float(d[0]), float(d[1])


def normalize_points(K: object, points: object) -> np.ndarray:
    """Pixel coordinates to normalized image coordinates ``K^-1 [u, v, 1]``.

    Parameters
    ----------
    K : array_like of shape (3, 3)
    points : array_like of shape (N, 2)

    Returns
    -------
    ndarray of shape (N, 2)
    """
    return _map_homogeneous(_check_k(K), points, inverse=True)


def denormalize_points(K: object, points: object) -> np.ndarray:
    """Normalized image coordinates to pixels ``K [x, y, 1]`` (inverse of `normalize_points`).

    Parameters
    ----------
    K : array_like of shape (3, 3)
    points : array_like of shape (N, 2)

    Returns
    -------
    ndarray of shape (N, 2)
    """
    return _map_homogeneous(_check_k(K), points)


def _map_homogeneous(m: np.ndarray, points: object, *, inverse: bool = False) -> np.ndarray:
    """Points (N, 2) through the 3 x 3 matrix `m` (or its inverse) in homogeneous coordinates."""
    p = check_points(points, "points")
    h = np.column_stack([p, np.ones(len(p))]) @ (np.linalg.inv(m) if inverse else m).T
    return h[:, :2] / h[:, 2:]


def _check_k(K: object) -> np.ndarray:
    k = np.asarray(K, dtype=np.float64)
    if k.shape != (3, 3) or not np.isfinite(k).all():
        raise ValueError(f"K must be a finite (3, 3) matrix; got shape {k.shape}")
    if abs(np.linalg.det(k)) < 1e-300:
        raise ValueError("K must be invertible")
    return k


def distort_points(points: object, k1: float, k2: float) -> np.ndarray:
    """Apply radial distortion to normalized coordinates ([3]_).

    Parameters
    ----------
    points : array_like of shape (N, 2)
        Undistorted normalized coordinates ``(x, y)``.
    k1, k2 : float
        Radial coefficients.

    Returns
    -------
    ndarray of shape (N, 2)
        ``(x, y) (1 + k1 r^2 + k2 r^4)`` with ``r^2 = x^2 + y^2``.
    """
    p = check_points(points, "points")
    r2 = np.sum(p * p, axis=1, keepdims=True)
    return p * (1.0 + k1 * r2 + k2 * r2 * r2)


def undistort_points(
    points: object, k1: float, k2: float, *, num_iter: int = 50, tolerance: float = 1e-14
) -> np.ndarray:
    """Invert `distort_points` by Newton's method on the radius.

    Parameters
    ----------
    points : array_like of shape (N, 2)
        Distorted normalized coordinates.
    k1, k2 : float
        Radial coefficients.
    num_iter : int, default 50
        Maximum Newton iterations.
    tolerance : float, default 1e-14
        Convergence tolerance on the radius.

    Returns
    -------
    ndarray of shape (N, 2)

    Raises
    ------
    ValueError
        If a point lies outside the range where the distortion is invertible
        (``d/dr [r (1 + k1 r^2 + k2 r^4)] <= 0`` before reaching it).

    Notes
    -----
    The distortion is radial, so only the radius ``r`` with
    ``r (1 + k1 r^2 + k2 r^4) = r_d`` has to be found; the direction is unchanged.
    """
    p = check_points(points, "points")
    rd = np.linalg.norm(p, axis=1)
    r = rd.copy()
    for _ in range(int(num_iter)):
        r2 = r * r
        f = r * (1.0 + k1 * r2 + k2 * r2 * r2) - rd
        df = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2
        if np.any(df <= 0.0):
            raise ValueError("points lie outside the invertible range of the distortion (k1, k2)")
        step = f / df
        r = r - step
        if np.all(np.abs(step) <= tolerance * np.maximum(1.0, r)):
            break
    r2 = r * r
    if not np.allclose(r * (1.0 + k1 * r2 + k2 * r2 * r2), rd, rtol=1e-10, atol=1e-12):
        raise ValueError("points lie outside the invertible range of the distortion (k1, k2)")
    scale = np.where(rd > 0.0, r / np.where(rd > 0.0, rd, 1.0), 1.0)
    return p * scale[:, None]


def project(
    camera: Camera, points: object, *, distortion: object | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Project world points to pixels.

    Parameters
    ----------
    camera : Camera
    points : array_like of shape (N, 3)
        World points.
    distortion : (float, float), optional
        Radial coefficients ``(k1, k2)`` applied to normalized coordinates.

    Returns
    -------
    uv : ndarray of shape (N, 2)
        Pixel coordinates; NaN for points at depth <= 0 (behind the camera).
    depth : ndarray of shape (N,)
        Camera-frame z of each point.
    """
    x = check_points(points, "points", dim=3)
    dist = _check_distortion(distortion)
    cam = x @ camera.R.T + camera.t
    depth = cam[:, 2].copy()
    front = depth > 0.0
    xy = np.full((len(x), 2), np.nan)
    xy[front] = cam[front, :2] / depth[front, None]
    if dist is not None and front.any():
        xy[front] = distort_points(xy[front], *dist)
    uv = np.full((len(x), 2), np.nan)
    if front.any():
        h = np.column_stack([xy[front], np.ones(int(front.sum()))]) @ camera.K.T
        uv[front] = h[:, :2] / h[:, 2:]
    return uv, depth


def backproject(
    camera: Camera, points: object, depth: object, *, distortion: object | None = None
) -> np.ndarray:
    """Lift pixels with known depth to world points (inverse of `project`).

    Parameters
    ----------
    camera : Camera
    points : array_like of shape (N, 2)
        Pixel coordinates.
    depth : array_like of shape (N,) or scalar
        Camera-frame z (> 0).
    distortion : (float, float), optional
        Radial coefficients ``(k1, k2)``; removed with `undistort_points`.

    Returns
    -------
    ndarray of shape (N, 3)
        World points ``R^T (z K^-1 [u, v, 1] - t)``.
    """
    p = check_points(points, "points")
    z = np.broadcast_to(np.asarray(depth, dtype=np.float64), (len(p),))
    if not np.isfinite(z).all() or np.any(z <= 0.0):
        raise ValueError("depth must be finite and > 0")
    dist = _check_distortion(distortion)
    xy = normalize_points(camera.K, p)
    if dist is not None:
        xy = undistort_points(xy, *dist)
    cam = np.column_stack([xy, np.ones(len(p))]) * z[:, None]
    return (cam - camera.t) @ camera.R


def camera_center(camera: Camera | RigidMotion) -> np.ndarray:
    """Optical centre in world coordinates, ``C = -R^T t``.

    Returns
    -------
    ndarray of shape (3,)
    """
    return -(camera.R.T @ camera.t)


def camera_to_c2w(camera: Camera | RigidMotion, *, convention: str = "opencv") -> np.ndarray:
    """Camera-to-world 4 x 4 matrix of a camera (the ``transform_matrix`` of transforms.json).

    Parameters
    ----------
    camera : Camera or RigidMotion
        World-to-camera pose in OpenCV axes.
    convention : {"opencv", "opengl"}, default "opencv"
        Camera axes of the returned matrix; "opengl" is the nerfstudio / D-NeRF one.

    Returns
    -------
    ndarray of shape (4, 4)
    """
    c2w = np.eye(4)
    c2w[:3, :3] = camera.R.T
    c2w[:3, 3] = camera_center(camera)
    if convention == "opengl":
        return opencv_to_opengl(c2w)
    if convention != "opencv":
        raise ValueError(f"convention must be 'opencv' or 'opengl'; got {convention!r}")
    return c2w


def camera_from_c2w(
    c2w: object, K: object, width: int, height: int, *, convention: str = "opencv"
) -> Camera:
    """Build a `Camera` from a camera-to-world matrix.

    Parameters
    ----------
    c2w : array_like of shape (4, 4) or (3, 4)
        Camera-to-world transform.
    K : array_like of shape (3, 3)
    width, height : int
    convention : {"opencv", "opengl"}, default "opencv"
        Camera axes of `c2w` ("opengl" for nerfstudio / D-NeRF ``transform_matrix``).

    Returns
    -------
    Camera
    """
    m = np.asarray(c2w, dtype=np.float64)
    if m.shape not in ((4, 4), (3, 4)) or not np.isfinite(m).all():
        raise ValueError(f"c2w must be a finite (4, 4) or (3, 4) matrix; got shape {m.shape}")
    full = np.eye(4)
    full[:3] = m[:3]
    if convention == "opengl":
        full = opengl_to_opencv(full)
    elif convention != "opencv":
        raise ValueError(f"convention must be 'opencv' or 'opengl'; got {convention!r}")
    rot = full[:3, :3].T
    return Camera(K, rot, -(rot @ full[:3, 3]), width, height)


def opencv_to_opengl(c2w: object) -> np.ndarray:
    """Change the camera axes of camera-to-world matrices from OpenCV to OpenGL.

    Parameters
    ----------
    c2w : array_like of shape (..., 4, 4)

    Returns
    -------
    ndarray of shape (..., 4, 4)
        ``c2w @ diag(1, -1, -1, 1)``: the y and z camera axes are flipped.
    """
    m = np.asarray(c2w, dtype=np.float64)
    if m.ndim < 2 or m.shape[-2:] != (4, 4):
        raise ValueError(f"c2w must have shape (..., 4, 4); got {m.shape}")
    return m @ OPENCV_TO_OPENGL


def opengl_to_opencv(c2w: object) -> np.ndarray:
    """Change the camera axes of camera-to-world matrices from OpenGL to OpenCV.

    Parameters
    ----------
    c2w : array_like of shape (..., 4, 4)

    Returns
    -------
    ndarray of shape (..., 4, 4)
    """
    return opencv_to_opengl(c2w)


def look_at(eye: object, target: object, *, up: object = (0.0, 0.0, 1.0)) -> RigidMotion:
    """World-to-camera pose (OpenCV axes) of a camera at `eye` looking at `target`.

    Parameters
    ----------
    eye, target : array_like of shape (3,)
        Camera centre and a point on the optical axis, distinct.
    up : array_like of shape (3,), default (0, 0, 1)
        World up direction; the camera y axis (down in the image) points along
        ``-up`` projected orthogonally to the viewing direction.

    Returns
    -------
    RigidMotion
        ``R`` has rows (right, down, forward); ``t = -R eye``.
    """
    e = np.asarray(eye, dtype=np.float64).reshape(-1)
    g = np.asarray(target, dtype=np.float64).reshape(-1)
    u = np.asarray(up, dtype=np.float64).reshape(-1)
    for name, v in (("eye", e), ("target", g), ("up", u)):
        if v.shape != (3,) or not np.isfinite(v).all():
            raise ValueError(f"{name} must be a finite 3-vector; got {v!r}")
    forward = g - e
    n = np.linalg.norm(forward)
    if n == 0.0:
        raise ValueError("target must differ from eye")
    forward /= n
    right = np.cross(forward, u)
    rn = np.linalg.norm(right)
    if rn < 1e-12 * max(np.linalg.norm(u), 1e-300):
        raise ValueError("up must not be parallel to the viewing direction target - eye")
    right /= rn
    down = np.cross(forward, right)
    rot = np.stack([right, down, forward])
    return RigidMotion(rot, -(rot @ e))


def interpolate_poses(
    pose0: RigidMotion | Camera, pose1: RigidMotion | Camera, alpha: float
) -> RigidMotion:
    """Interpolate two world-to-camera poses.

    Parameters
    ----------
    pose0, pose1 : RigidMotion or Camera
    alpha : float
        0 gives `pose0`, 1 gives `pose1`.

    Returns
    -------
    RigidMotion
        Rotation by quaternion slerp; the camera centre moves on the straight line
        between the two centres (so the path does not depend on the world origin).
    """
    a = float(alpha)
    if not np.isfinite(a):
        raise ValueError(f"alpha must be finite; got {alpha!r}")
    q = quat_slerp(matrix_to_quat(pose0.R), matrix_to_quat(pose1.R), a)
    rot = project_to_so3(quat_to_matrix(q))
    center = (1.0 - a) * camera_center(pose0) + a * camera_center(pose1)
    return RigidMotion(rot, -(rot @ center))
