"""Two-view geometry: fundamental and essential matrices, relative pose, triangulation.

Convention: correspondences ``x0`` (first view) and ``x1`` (second view) satisfy
``x1^T F x0 = 0`` in homogeneous pixel coordinates, and ``E = K1^T F K0``. The
relative pose ``(R, t)`` maps first-camera coordinates to the second camera,
``X1 = R X0 + t``, so the cameras are ``K0 [I | 0]`` and ``K1 [R | t]``.

References
----------
.. [1] R. Hartley, "In defense of the eight-point algorithm", IEEE TPAMI 19(6), 1997.
.. [2] R. Hartley, A. Zisserman, "Multiple View Geometry in Computer Vision", 2nd ed.,
   2004: section 11.4 (Sampson distance), 9.6 (essential matrix decomposition),
   12.2 (linear triangulation).
.. [3] D. Nister, "An efficient solution to the five-point relative pose problem",
   IEEE TPAMI 26(6), 2004 (through OpenCV's ``findEssentialMat``).
.. [4] P. A. Beardsley, A. Zisserman, D. W. Murray, "Navigation using affine structure
   from motion", ECCV 1994 (the midpoint method).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from motion4d._validate import check_points
from motion4d.geometry.motion_models import (
    FailedEstimation,
    as_indices,
    check_pair,
    degenerate_pair,
    hartley_normalization,
    hartley_normalized,
)
from motion4d.geometry.robust import RansacResult, ransac
from motion4d.types import Camera, RigidMotion

__all__ = [
    "EssentialResult",
    "FundamentalModel",
    "decompose_essential",
    "estimate_essential",
    "estimate_fundamental",
    "recover_pose",
    "triangulate_dlt",
    "triangulate_midpoint",
]


def _eight_point_rows(s: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Rows kron(x1, x0) of the (..., N, 9) system x1^T F x0 = 0."""
    x0, y0 = s[..., 0], s[..., 1]
    x1, y1 = d[..., 0], d[..., 1]
    one = np.ones_like(x0)
    return np.stack([x1 * x0, x1 * y0, x1, y1 * x0, y1 * y0, y1, x0, y0, one], axis=-1)


def _enforce_rank2(f: np.ndarray) -> np.ndarray:
    u, sv, vt = np.linalg.svd(f)
    sv = sv.copy()
    sv[..., 2] = 0.0
    return (u * sv[..., None, :]) @ vt


def _normalise_f(f: np.ndarray) -> np.ndarray:
    return f / np.linalg.norm(f, axis=(-2, -1), keepdims=True)


class FundamentalModel:
    """The fundamental matrix F of two views, ``x1^T F x0 = 0`` (7 dof, rank 2).

    Estimated with Hartley's normalized eight-point algorithm [1]_: points are
    normalised in each image, the 8 x 9 (or N x 9) linear system is solved by SVD,
    the rank-2 constraint is enforced by zeroing the smallest singular value, and
    the result is denormalised. Residuals are Sampson distances [2]_ in pixels.
    It follows the model protocol of `motion4d.geometry.ransac`.

    Parameters
    ----------
    matrix : array_like of shape (3, 3)
        A rank-2 matrix (scaled here to unit Frobenius norm).
    """

    name: ClassVar[str] = "fundamental"
    min_samples: ClassVar[int] = 8
    message = ""

    @classmethod
    def from_trusted(cls, matrix: np.ndarray) -> FundamentalModel:
        """Wrap a solver's matrix (scaled to unit norm) without the rank-2 check."""
        obj = cls.__new__(cls)
        m = _normalise_f(np.array(matrix, dtype=np.float64))
        m.setflags(write=False)
        obj.matrix = m
        return obj

    def __init__(self, matrix: object) -> None:
        m = np.array(matrix, dtype=np.float64)
        if m.shape != (3, 3) or not np.isfinite(m).all():
            raise ValueError(f"matrix must be a finite (3, 3) array; got shape {m.shape}")
        sv = np.linalg.svd(m, compute_uv=False)
        if sv[0] == 0.0 or sv[1] <= 1e-12 * sv[0]:
            raise ValueError("matrix of a fundamental model must have rank 2")
        if sv[2] > 1e-8 * sv[0]:
            raise ValueError("matrix of a fundamental model must be singular (rank 2)")
        m = _normalise_f(m)
        m.setflags(write=False)
        self.matrix = m

    def __bool__(self) -> bool:
        return True

    def __repr__(self) -> str:
        return f"FundamentalModel({np.array2string(self.matrix, precision=6)})"

    @classmethod
    def estimate(
        cls, src: object, dst: object, *, weights: object | None = None
    ) -> FundamentalModel | FailedEstimation:
        """Normalized eight-point estimate from N >= 8 correspondences.

        Parameters
        ----------
        src, dst : array_like of shape (N, 2)
            Points x0 in the first and x1 in the second view.
        weights : array_like of shape (N,), optional
            Weights of the algebraic residuals.

        Returns
        -------
        FundamentalModel or FailedEstimation
            Falsy for degenerate data (repeated points, fewer than 8 points in
            general position, e.g. a planar scene seen from two views).
        """
        s, d = check_pair(src, dst, cls.min_samples, "a fundamental matrix")
        w = None
        if weights is not None:
            w = np.asarray(weights, dtype=np.float64)
            if w.shape != (len(s),) or not np.isfinite(w).all() or np.any(w < 0):
                raise ValueError(f"weights must be finite, >= 0 and of shape ({len(s)},)")
        return cls._estimate(s, d, w)

    @classmethod
    def _estimate(cls, src, dst, w):
        msg = degenerate_pair(src, dst, w, need_2d=True)
        if msg is not None:
            return FailedEstimation(msg)
        sn, dn, t0, t1 = hartley_normalized(src, dst)
        a = _eight_point_rows(sn, dn)
        if w is not None:
            a = a * np.sqrt(w)[:, None]
        _, sv, vt = np.linalg.svd(a, full_matrices=len(a) < 9)
        if sv[7] <= 1e-9 * sv[0]:
            return FailedEstimation(
                "fundamental matrix is undetermined (points not in general position, "
                "e.g. a planar scene or pure rotation)"
            )
        f = t1.T @ _enforce_rank2(vt[-1].reshape(3, 3)) @ t0
        try:
            return cls(_enforce_rank2(f))
        except ValueError as err:
            return FailedEstimation(f"degenerate data: {err}")

    @classmethod
    def sample_ok(cls, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """(B,) mask of the (B, 8, 2) minimal samples worth fitting: all of them."""
        return np.ones(len(src), dtype=bool)

    @classmethod
    def subset_fitter(cls, src: np.ndarray, dst: np.ndarray) -> _EightPointSubsets:
        """Normalised eight-point moments of all points, for repeated subset fits."""
        return _EightPointSubsets(src, dst)

    @classmethod
    def fit_minimal_batch(cls, src, dst):
        """Normalized eight-point solutions of (B, 8, 2) samples (null vectors in numba)."""
        from motion4d.geometry._kernels import null_vectors

        sn, dn, t0, t1 = hartley_normalized(src, dst)
        h, ok = null_vectors(np.ascontiguousarray(_eight_point_rows(sn, dn)), 1e-9)
        f = _enforce_rank2(h.reshape(-1, 3, 3))
        f = _normalise_f(np.swapaxes(t1, -1, -2) @ f @ t0)  # the denormalisation keeps rank 2
        return f, ok & np.isfinite(f).all(axis=(1, 2))

    @classmethod
    def _fit_minimal_reference(cls, src, dst):
        """Readable numpy reference of `fit_minimal_batch` (batched SVD)."""
        sn, dn, t0, t1 = hartley_normalized(src, dst)
        a = _eight_point_rows(sn, dn)
        _, sv, vt = np.linalg.svd(a)
        ok = sv[:, 7] > 1e-9 * sv[:, 0]
        f = _enforce_rank2(vt[:, -1].reshape(-1, 3, 3))
        f = np.swapaxes(t1, -1, -2) @ f @ t0
        f = _normalise_f(_enforce_rank2(f))
        return f, ok & np.isfinite(f).all(axis=(1, 2))

    @classmethod
    def residuals_batch(cls, matrices, src, dst):
        """Sampson distances (pixels) of (..., 3, 3) hypotheses -> (..., N) (numba kernel)."""
        from motion4d.geometry._kernels import sampson_err

        m = np.ascontiguousarray(matrices, dtype=np.float64)
        r = sampson_err(m.reshape(-1, 3, 3), np.ascontiguousarray(src), np.ascontiguousarray(dst))
        return r.reshape(*m.shape[:-2], len(src))

    @classmethod
    def _residuals_reference(cls, matrices, src, dst):
        """Readable numpy reference of `residuals_batch`."""
        f = np.asarray(matrices)
        x0 = np.column_stack([src, np.ones(len(src))])
        x1 = np.column_stack([dst, np.ones(len(dst))])
        fx0 = np.einsum("...ij,nj->...ni", f, x0)
        ftx1 = np.einsum("...ji,nj->...ni", f, x1)
        num = np.sum(x1 * fx0, axis=-1)
        den = fx0[..., 0] ** 2 + fx0[..., 1] ** 2 + ftx1[..., 0] ** 2 + ftx1[..., 1] ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.abs(num) / np.sqrt(den)
        r[~np.isfinite(r)] = np.inf
        return r

    def residuals(self, src: object, dst: object) -> np.ndarray:
        """Sampson distances (first-order geometric error, pixels).

        ``|x1^T F x0| / sqrt((F x0)_1^2 + (F x0)_2^2 + (F^T x1)_1^2 + (F^T x1)_2^2)``.

        Parameters
        ----------
        src, dst : array_like of shape (N, 2)

        Returns
        -------
        ndarray of shape (N,)
        """
        s, d = check_pair(src, dst, 0, "a fundamental matrix")
        return self.residuals_batch(self.matrix, s, d)

    def epipolar_lines(self, points: object, *, view: int = 0) -> np.ndarray:
        """Epipolar lines ``(a, b, c)`` (with ``a^2 + b^2 = 1``) in the other view.

        Parameters
        ----------
        points : array_like of shape (N, 2)
            Points in view `view` (0 or 1).
        view : {0, 1}, default 0

        Returns
        -------
        ndarray of shape (N, 3)
        """
        p = check_points(points, "points")
        h = np.column_stack([p, np.ones(len(p))])
        if view == 0:
            lines = h @ self.matrix.T
        elif view == 1:
            lines = h @ self.matrix
        else:
            raise ValueError(f"view must be 0 or 1; got {view!r}")
        return lines / np.linalg.norm(lines[:, :2], axis=1, keepdims=True)

    def refine_trusted(self, src, dst, w):
        """Weighted normalised eight-point refit on trusted inliers."""
        return self._estimate(src, dst, w)


class _EightPointSubsets:
    """Normalized eight-point fits of subsets of fixed correspondences (LO-RANSAC).

    Points are normalised once; ``fit(mask)`` accumulates ``A^T A`` of the
    selected points, takes its smallest eigenvector and enforces rank 2.
    """

    def __init__(self, src: np.ndarray, dst: np.ndarray) -> None:
        from motion4d.geometry._kernels import hartley_pair

        self.sn, self.dn, self.t0, self.t1 = hartley_pair(src, dst)

    def fit(self, select: np.ndarray, model: object = None):
        from motion4d.geometry._kernels import eight_point_fit

        idx = as_indices(select)
        if len(idx) < 8:
            return FailedEstimation("fewer than 8 points")
        # rank 2 in normalised coordinates; the invertible denormalisation keeps it
        f, ok = eight_point_fit(self.sn, self.dn, idx, self.t0, self.t1)
        if not ok:
            return FailedEstimation("degenerate sample")
        return FundamentalModel.from_trusted(f)

    def fit_batch(self, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`fit` of each row of a (B, k >= 8) index array: (B, 3, 3) matrices, (B,) ok."""
        from motion4d.geometry._kernels import eight_point_fit_batch

        idx = np.ascontiguousarray(indices, dtype=np.int64)
        if idx.shape[1] < 8:
            return np.zeros((len(idx), 3, 3)), np.zeros(len(idx), dtype=bool)
        return eight_point_fit_batch(self.sn, self.dn, idx, self.t0, self.t1)


def estimate_fundamental(
    pts0: object,
    pts1: object,
    *,
    robust: str = "lo-ransac",
    threshold: float = 1.0,
    confidence: float = 0.99,
    max_iter: int = 2000,
    rng: int | np.random.Generator | None = None,
) -> RansacResult:
    """Estimate the fundamental matrix of two views.

    Parameters
    ----------
    pts0, pts1 : array_like of shape (N, 2)
        Corresponding pixels, N >= 8.
    robust : {"none", "ransac", "lo-ransac"}, default "lo-ransac"
        "none" is the normalized eight-point algorithm [1]_ on all points.
    threshold : float, default 1.0
        Inlier threshold on the Sampson distance (pixels).
    confidence, max_iter, rng
        See `motion4d.geometry.ransac`.

    Returns
    -------
    RansacResult
        ``.model`` is a `FundamentalModel`; falsy with a message on failure.
    """
    if robust == "none":
        model = FundamentalModel.estimate(pts0, pts1)
        s = check_points(pts0, "pts0")
        d = check_points(pts1, "pts1")
        if not model:
            return RansacResult(
                None, np.zeros(len(s), dtype=bool), 0, math.inf, math.inf, model.message
            )
        r = model.residuals(s, d)
        inl = r <= threshold
        rmse = float(np.sqrt(np.mean(r[inl] ** 2))) if inl.any() else math.inf
        return RansacResult(model, inl, 0, float(np.minimum(r * r, threshold**2).sum()), rmse)
    if robust not in ("ransac", "lo-ransac"):
        raise ValueError(f"robust must be 'none', 'ransac' or 'lo-ransac'; got {robust!r}")
    return ransac(
        pts0,
        pts1,
        FundamentalModel,
        threshold=threshold,
        confidence=confidence,
        max_iter=max_iter,
        local_optimization=robust == "lo-ransac",
        rng=rng,
    )


def decompose_essential(E: object) -> list[tuple[np.ndarray, np.ndarray]]:
    """The four candidate poses ``(R, t)`` of an essential matrix ([2]_ result 9.19).

    Parameters
    ----------
    E : array_like of shape (3, 3)

    Returns
    -------
    list of (ndarray of shape (3, 3), ndarray of shape (3,))
        ``(U W V^T, u3), (U W V^T, -u3), (U W^T V^T, u3), (U W^T V^T, -u3)`` with unit t.
    """
    e = np.asarray(E, dtype=np.float64)
    if e.shape != (3, 3) or not np.isfinite(e).all():
        raise ValueError(f"E must be a finite (3, 3) matrix; got shape {e.shape}")
    u, _, vt = np.linalg.svd(e)
    if np.linalg.det(u) < 0:
        u = -u
    if np.linalg.det(vt) < 0:
        vt = -vt
    w = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    r1 = u @ w @ vt
    r2 = u @ w.T @ vt
    t = u[:, 2]
    return [(r1, t), (r1, -t), (r2, t), (r2, -t)]


@dataclass(frozen=True)
class EssentialResult:
    """Essential matrix and relative pose; falsy (with `message`) on failure.

    Attributes
    ----------
    E : ndarray of shape (3, 3) or None
    pose : RigidMotion or None
        Second camera from first, ``X1 = R X0 + t`` with ``|t| = 1``.
    inliers : ndarray of shape (N,), bool
    message : str
    """

    E: np.ndarray | None
    pose: RigidMotion | None
    inliers: np.ndarray
    message: str = ""

    def __bool__(self) -> bool:
        return self.E is not None


def recover_pose(E: object, x0: object, x1: object) -> tuple[RigidMotion, np.ndarray]:
    """Pick the decomposition of E that puts the most points in front of both cameras.

    Parameters
    ----------
    E : array_like of shape (3, 3)
    x0, x1 : array_like of shape (N, 2)
        Normalized image coordinates (``K^-1`` applied) in the two views.

    Returns
    -------
    pose : RigidMotion
    in_front : ndarray of shape (N,), bool
        Points triangulated in front of both cameras for that pose.
    """
    a, b = check_pair(x0, x1, 1, "recover_pose")
    p0 = np.hstack([np.eye(3), np.zeros((3, 1))])
    best = None
    for r, t in decompose_essential(E):
        p1 = np.hstack([r, t[:, None]])
        with np.errstate(invalid="ignore", divide="ignore"):
            x = _triangulate(np.stack([p0, p1]), np.stack([a, b]))
        z0 = x[:, 2]
        z1 = x @ r[2] + t[2]
        front = np.isfinite(z0) & (z0 > 0) & (z1 > 0)
        if best is None or front.sum() > best[2].sum():
            best = (r, t, front)
    assert best is not None
    return RigidMotion(best[0], best[1]), best[2]


def estimate_essential(
    pts0: object,
    pts1: object,
    K0: object,
    K1: object | None = None,
    *,
    method: str = "8point",
    robust: str = "lo-ransac",
    threshold: float = 1.0,
    confidence: float = 0.99,
    max_iter: int = 2000,
    rng: int | np.random.Generator | None = None,
) -> EssentialResult:
    """Estimate the essential matrix and the relative pose of two calibrated views.

    Parameters
    ----------
    pts0, pts1 : array_like of shape (N, 2)
        Corresponding pixels.
    K0 : array_like of shape (3, 3)
        Intrinsics of the first view.
    K1 : array_like of shape (3, 3), optional
        Intrinsics of the second view (`K0` by default).
    method : {"8point", "5point"}, default "8point"
        "8point": robust fundamental matrix (`estimate_fundamental`), then
        ``E = K1^T F K0`` projected onto the essential manifold (two equal singular
        values). "5point": Nister's solver [3]_ inside OpenCV's RANSAC (`robust`
        must then be "ransac"; the threshold is converted with the mean focal length).
    robust : {"none", "ransac", "lo-ransac"}, default "lo-ransac"
    threshold : float, default 1.0
        Inlier threshold (pixels).
    confidence, max_iter, rng
        See `motion4d.geometry.ransac`.

    Returns
    -------
    EssentialResult
    """
    s = check_points(pts0, "pts0")
    d = check_points(pts1, "pts1")
    k0 = np.asarray(K0, dtype=np.float64)
    k1 = k0 if K1 is None else np.asarray(K1, dtype=np.float64)
    for name, k in (("K0", k0), ("K1", k1)):
        if k.shape != (3, 3) or not np.isfinite(k).all() or abs(np.linalg.det(k)) < 1e-300:
            raise ValueError(f"{name} must be a finite invertible (3, 3) matrix")
    if len(s) != len(d):
        raise ValueError(f"pts1 must have as many points as pts0 ({len(s)}); got {len(d)}")
    n0 = np.column_stack([s, np.ones(len(s))]) @ np.linalg.inv(k0).T
    n1 = np.column_stack([d, np.ones(len(d))]) @ np.linalg.inv(k1).T
    n0, n1 = n0[:, :2], n1[:, :2]
    if method == "5point":
        if robust != "ransac":
            raise ValueError("method '5point' runs OpenCV's RANSAC: use robust='ransac'")
        if len(s) < 5:
            raise ValueError(f"the five-point method needs at least 5 points; got {len(s)}")
        import cv2

        focal = 0.25 * (k0[0, 0] + k0[1, 1] + k1[0, 0] + k1[1, 1])
        e, mask = cv2.findEssentialMat(
            n0,
            n1,
            np.eye(3),
            method=cv2.RANSAC,
            prob=confidence,
            threshold=threshold / focal,
            maxIters=int(max_iter),
        )
        if e is None or e.shape[0] < 3:
            return EssentialResult(
                None,
                None,
                np.zeros(len(s), dtype=bool),
                "five-point RANSAC found no essential matrix",
            )
        e = e[:3]
        inl = mask.ravel().astype(bool)
    elif method == "8point":
        res = estimate_fundamental(
            s,
            d,
            robust=robust,
            threshold=threshold,
            confidence=confidence,
            max_iter=max_iter,
            rng=rng,
        )
        if not res:
            return EssentialResult(None, None, res.inliers, res.message)
        e = k1.T @ res.model.matrix @ k0
        inl = res.inliers
    else:
        raise ValueError(f"method must be '8point' or '5point'; got {method!r}")
    u, _, vt = np.linalg.svd(e)
    e = u @ np.diag([1.0, 1.0, 0.0]) @ vt
    pose, front = recover_pose(e, n0[inl], n1[inl])
    if not front.any():
        return EssentialResult(None, None, inl, "no point lies in front of both cameras")
    return EssentialResult(e / np.linalg.norm(e), pose, inl)


def _projection_matrices(projections: Sequence[object]) -> np.ndarray:
    mats = []
    for i, p in enumerate(projections):
        if isinstance(p, Camera):
            mats.append(p.projection_matrix())
            continue
        m = np.asarray(p, dtype=np.float64)
        if m.shape != (3, 4) or not np.isfinite(m).all():
            raise ValueError(f"projections[{i}] must be a Camera or a finite (3, 4) matrix")
        mats.append(m)
    if len(mats) < 2:
        raise ValueError(f"projections must hold at least 2 views; got {len(mats)}")
    return np.stack(mats)


def _triangulate(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linear triangulation of (V, N, 2) points with (V, 3, 4) projections -> (N, 3)."""
    # Condition each view: normalise the points and premultiply P accordingly ([2]_ 12.2).
    t = hartley_normalization(x)
    pn = t @ p
    xn = np.einsum("vij,vnj->vni", t[:, :2, :2], x) + t[:, None, :2, 2]
    rows0 = xn[..., 0:1] * pn[:, None, 2, :] - pn[:, None, 0, :]
    rows1 = xn[..., 1:2] * pn[:, None, 2, :] - pn[:, None, 1, :]
    a = np.concatenate([rows0, rows1], axis=0).transpose(1, 0, 2)  # (N, 2V, 4)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    _, _, vt = np.linalg.svd(a)
    h = vt[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = h[:, :3] / h[:, 3:]
    out[~np.isfinite(out).all(axis=1)] = np.nan
    return out


def triangulate_dlt(projections: Sequence[object], points: object) -> np.ndarray:
    """Linear (DLT) triangulation from two or more views ([2]_ section 12.2).

    Parameters
    ----------
    projections : sequence of Camera or array_like of shape (3, 4)
        V >= 2 cameras or projection matrices.
    points : array_like of shape (V, N, 2)
        Pixel coordinates of N points in each view.

    Returns
    -------
    ndarray of shape (N, 3)
        World points; NaN rows for points at infinity (h4 = 0).
    """
    p = _projection_matrices(projections)
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 3 or x.shape[0] != len(p) or x.shape[2] != 2:
        raise ValueError(f"points must have shape ({len(p)}, N, 2); got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("points contains NaN or infinite coordinates")
    return _triangulate(p, x)


def triangulate_midpoint(
    camera0: Camera, camera1: Camera, points0: object, points1: object
) -> np.ndarray:
    """Midpoint triangulation: the middle of the shortest segment between the two rays [4]_.

    Parameters
    ----------
    camera0, camera1 : Camera
    points0, points1 : array_like of shape (N, 2)
        Pixel coordinates in each view.

    Returns
    -------
    ndarray of shape (N, 3)
        World points; NaN rows where the rays are parallel.
    """
    a, b = check_pair(points0, points1, 1, "triangulate_midpoint")
    c0 = -(camera0.R.T @ camera0.t)
    c1 = -(camera1.R.T @ camera1.t)
    d0 = np.column_stack([a, np.ones(len(a))]) @ np.linalg.inv(camera0.K).T @ camera0.R
    d1 = np.column_stack([b, np.ones(len(b))]) @ np.linalg.inv(camera1.K).T @ camera1.R
    d0 /= np.linalg.norm(d0, axis=1, keepdims=True)
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    # Solve [d0 -d1] [s, u]^T ~ c1 - c0 in the least-squares sense for each point.
    base = c1 - c0
    dd = np.sum(d0 * d1, axis=1)
    e0 = d0 @ base
    e1 = d1 @ base
    den = 1.0 - dd * dd
    par = den <= 1e-14
    safe = np.where(par, 1.0, den)
    s = (e0 - dd * e1) / safe
    u = (dd * e0 - e1) / safe
    out = 0.5 * ((c0 + s[:, None] * d0) + (c1 + u[:, None] * d1))
    out[par] = np.nan
    return out
