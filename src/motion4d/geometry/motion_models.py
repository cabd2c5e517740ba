"""The 2D parametric motion models: translation, Euclidean, similarity, affine, homography.

Each model is a small class around a 3 x 3 homogeneous matrix acting on (x, y)
pixel coordinates. ``Model.estimate(src, dst)`` fits it to correspondences and
returns either a model (truthy) or a `FailedEstimation` (falsy, with a
``.message``) for degenerate data such as repeated or collinear points; it
raises ``ValueError`` for invalid input (wrong shapes, non-finite values, fewer
points than ``min_samples``).

The hierarchy follows Rabaud's report (section 2.3 and appendix A):

============== ============ ===================================================
model          min_samples  matrix
============== ============ ===================================================
translation    1            ``[[1, 0, tx], [0, 1, ty], [0, 0, 1]]``
euclidean      2            ``[[c, -s, tx], [s, c, ty], [0, 0, 1]]``, c^2 + s^2 = 1
similarity     2            ``[[a, -b, tx], [b, a, ty], [0, 0, 1]]`` (metric)
affine         3            ``[[a, b, tx], [c, d, ty], [0, 0, 1]]``
homography     4            any invertible 3 x 3, normalised so that h33 = 1
============== ============ ===================================================

References
----------
.. [1] V. Rabaud, the motion report of the project, section 2.3 and appendix A
   (the hierarchy of 2D motion models).
.. [2] R. Hartley, "In defense of the eight-point algorithm", IEEE TPAMI 19(6),
   1997 (the normalisation used by the homography DLT).
.. [3] S. Umeyama, "Least-squares estimation of transformation parameters
   between two point patterns", IEEE TPAMI 13(4), 1991.
.. [4] R. Hartley, A. Zisserman, "Multiple View Geometry in Computer Vision",
   2nd ed., 2004, algorithm 4.2 (normalized DLT) and section 4.2.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from motion4d._registry import Registry
from motion4d._validate import check_points

__all__ = [
    "MODELS",
    "AffineModel",
    "EuclideanModel",
    "FailedEstimation",
    "HomographyModel",
    "MotionModel",
    "SimilarityModel",
    "TranslationModel",
    "get_model",
]

# Relative tolerance on singular values below which a point set counts as
# collinear / coincident, i.e. rank deficient up to floating-point rounding.
_RANK_TOL = 1e-9


class FailedEstimation:
    """The falsy result of an estimation on degenerate data.

    Parameters
    ----------
    message : str
        Why the estimation failed.
    """

    def __init__(self, message: str) -> None:
        self.message = message

    def __bool__(self) -> bool:
        return False

    def __repr__(self) -> str:
        return f"FailedEstimation({self.message!r})"


def check_pair(src: object, dst: object, min_points: int, name: str) -> tuple[np.ndarray, ...]:
    """Validate a pair of (N, 2) point sets of equal length with at least `min_points` points."""
    s = check_points(src, "src")
    d = check_points(dst, "dst")
    if len(s) != len(d):
        raise ValueError(f"dst must have as many points as src ({len(s)}); got {len(d)}")
    if len(s) < min_points:
        raise ValueError(
            f"{name} needs at least {min_points} correspondences (src, dst); got {len(s)}"
        )
    return s, d


def _check_weights(weights: object | None, n: int) -> np.ndarray | None:
    if weights is None:
        return None
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n,):
        raise ValueError(f"weights must have shape ({n},); got {w.shape}")
    if not np.isfinite(w).all() or np.any(w < 0.0):
        raise ValueError("weights must be finite and >= 0")
    if w.sum() <= 0.0:
        raise ValueError("weights must not all be zero")
    return w


def _spread(points: np.ndarray, w: np.ndarray | None) -> tuple[np.ndarray, float, float]:
    """Return the weighted centroid and the two singular values of the centred points."""
    if w is None:
        c = points.mean(axis=0)
        centred = points - c
    else:
        c = (w[:, None] * points).sum(axis=0) / w.sum()
        centred = np.sqrt(w)[:, None] * (points - c)
    sv = np.linalg.svd(centred, compute_uv=False)
    s0 = float(sv[0]) if len(sv) else 0.0
    s1 = float(sv[1]) if len(sv) > 1 else 0.0
    return c, s0, s1


def _degenerate_message(points: np.ndarray, w: np.ndarray | None, name: str, *, need_2d: bool):
    c, s0, s1 = _spread(points, w)
    scale = max(1.0, float(np.abs(c).max()))
    if s0 <= _RANK_TOL * scale * max(1.0, np.sqrt(len(points))):
        return f"{name} points are all identical (repeated points)"
    if need_2d and s1 <= _RANK_TOL * s0 * 10.0:
        return f"{name} points are collinear"
    return None


def degenerate_pair(
    src: np.ndarray, dst: np.ndarray, w: np.ndarray | None, *, need_2d: bool
) -> str | None:
    """The degeneracy message of `src`, else of `dst` (None when both are fine)."""
    return _degenerate_message(src, w, "src", need_2d=need_2d) or _degenerate_message(
        dst, w, "dst", need_2d=need_2d
    )


def as_mask(select: np.ndarray, n: int) -> np.ndarray:
    """`select` (a bool mask or an index array into n points) as a bool mask of length n."""
    if select.dtype != np.bool_:
        mask = np.zeros(n, dtype=bool)
        mask[select] = True
        select = mask
    return select


def as_indices(select: np.ndarray) -> np.ndarray:
    """`select` (a bool mask or an index array) as an int64 index array."""
    if select.dtype == np.bool_:
        return np.flatnonzero(select)
    return np.asarray(select, dtype=np.int64)


def hartley_normalization(points: np.ndarray) -> np.ndarray:
    """Similarity T moving the centroid to 0 and the mean distance to sqrt(2) ([2]_).

    Parameters
    ----------
    points : ndarray of shape (..., N, 2)

    Returns
    -------
    ndarray of shape (..., 3, 3)
    """
    c = points.mean(axis=-2)
    d = np.sqrt(np.sum((points - c[..., None, :]) ** 2, axis=-1)).mean(axis=-1)
    s = np.sqrt(2.0) / np.where(d > 0.0, d, 1.0)
    t = np.zeros((*points.shape[:-2], 3, 3))
    t[..., 0, 0] = s
    t[..., 1, 1] = s
    t[..., 0, 2] = -s * c[..., 0]
    t[..., 1, 2] = -s * c[..., 1]
    t[..., 2, 2] = 1.0
    return t


def hartley_normalized(
    src: np.ndarray, dst: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Both point sets Hartley-normalised ([2]_): the one normalisation of every estimator.

    Parameters
    ----------
    src, dst : ndarray of shape (N, 2) or (B, N, 2)
        Correspondences (one set, or a batch of minimal samples).

    Returns
    -------
    sn, dn : ndarray of the shape of `src`
        ``T_src x`` and ``T_dst x'`` in inhomogeneous coordinates.
    ts, td : ndarray of shape (3, 3) or (B, 3, 3)
        The similarities (`hartley_normalization`); a model fitted to (sn, dn) is
        denormalised as ``inv(td) @ M @ ts`` (a homography) or ``td.T @ F @ ts`` (a
        fundamental matrix).
    """
    ts = hartley_normalization(src)
    td = hartley_normalization(dst)
    return _apply_similarity(ts, src), _apply_similarity(td, dst), ts, td


def _apply_similarity(t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``T x`` for (N, 2) points and one (3, 3) T, or (B, N, 2) points and (B, 3, 3) T."""
    if points.ndim == 2:
        return points @ t[:2, :2].T + t[:2, 2]
    return np.einsum("bij,bnj->bni", t[:, :2, :2], points) + t[:, None, :2, 2]


def _apply_matrix(m: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply (..., 3, 3) matrices to (N, 2) points -> (..., N, 2); infinity maps to inf."""
    x = points[:, 0]
    y = points[:, 1]
    m = m[..., None, :, :]
    u = m[..., 0, 0] * x + m[..., 0, 1] * y + m[..., 0, 2]
    v = m[..., 1, 0] * x + m[..., 1, 1] * y + m[..., 1, 2]
    w = m[..., 2, 0] * x + m[..., 2, 1] * y + m[..., 2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.stack([u / w, v / w], axis=-1)
    out[~np.isfinite(out)] = np.inf
    return out


class MotionModel:
    """Base class of the 2D motion models (a 3 x 3 homogeneous matrix).

    Parameters
    ----------
    matrix : array_like of shape (3, 3), optional
        The transform; the identity by default. It is checked against the
        model's structure (e.g. a `TranslationModel` accepts only translations).

    Attributes
    ----------
    matrix : ndarray of shape (3, 3), float64
        Read-only homogeneous matrix mapping ``[x, y, 1]`` of src to dst.
    message : str
        Empty for a successful estimate (results of `estimate` are truthy).
    """

    name: ClassVar[str] = "motion"
    min_samples: ClassVar[int] = 0
    num_params: ClassVar[int] = 0
    _rank: ClassVar[int] = 0
    message = ""

    def __init__(self, matrix: object | None = None) -> None:
        m = np.eye(3) if matrix is None else np.array(matrix, dtype=np.float64)
        if m.shape != (3, 3) or not np.isfinite(m).all():
            raise ValueError(f"matrix must be a finite (3, 3) array; got shape {m.shape}")
        m = self._canonical(m)
        self._check_structure(m)
        m.setflags(write=False)
        self.matrix = m

    # -- structure ------------------------------------------------------------
    @staticmethod
    def _canonical(m: np.ndarray) -> np.ndarray:
        return m

    def _check_structure(self, m: np.ndarray) -> None:
        tol = 1e-9 * max(1.0, float(np.abs(m).max()))
        if np.abs(m[2] - [0.0, 0.0, 1.0]).max() > tol:
            raise ValueError(f"matrix of a {self.name} model must have last row [0, 0, 1]")
        if abs(np.linalg.det(m[:2, :2])) <= 1e-300:
            raise ValueError(f"matrix of a {self.name} model must be invertible")

    @classmethod
    def from_trusted(cls, matrix: np.ndarray) -> MotionModel:
        """Wrap a matrix from a solver without the structure checks (RANSAC's inner loops)."""
        obj = cls.__new__(cls)
        m = cls._canonical(np.array(matrix, dtype=np.float64))
        m.setflags(write=False)
        obj.matrix = m
        return obj

    def __bool__(self) -> bool:
        return True

    def __repr__(self) -> str:
        return f"{type(self).__name__}({np.array2string(self.matrix, precision=6)})"

    @property
    def params(self) -> np.ndarray:
        """The model's free parameters (length `num_params`)."""
        raise NotImplementedError

    # -- estimation -----------------------------------------------------------
    @classmethod
    def estimate(
        cls, src: object, dst: object, *, weights: object | None = None
    ) -> MotionModel | FailedEstimation:
        """Least-squares fit to correspondences ``dst ~ T(src)``.

        Parameters
        ----------
        src, dst : array_like of shape (N, 2)
            Corresponding points, N >= `min_samples`.
        weights : array_like of shape (N,), optional
            Non-negative weights of the squared residuals.

        Returns
        -------
        model or FailedEstimation
            The fitted model, or a falsy result with ``.message`` for degenerate
            data (repeated or collinear points).

        Raises
        ------
        ValueError
            Wrong shapes, mismatched lengths, non-finite coordinates or fewer
            than `min_samples` points.
        """
        s, d = check_pair(src, dst, cls.min_samples, f"a {cls.name} model")
        w = _check_weights(weights, len(s))
        return cls._estimate(s, d, w)

    @classmethod
    def _estimate(
        cls, src: np.ndarray, dst: np.ndarray, w: np.ndarray | None
    ) -> MotionModel | FailedEstimation:
        """Validated-input estimation (used by RANSAC)."""
        msg = cls._degenerate(src, dst, w)
        if msg is not None:
            return FailedEstimation(msg)
        m = cls._fit(src, dst, w)
        if isinstance(m, str):
            return FailedEstimation(m)
        if not np.isfinite(m).all():
            return FailedEstimation(f"{cls.name} estimate is not finite (degenerate data)")
        try:
            return cls(m)
        except ValueError as err:
            return FailedEstimation(f"degenerate data: {err}")

    @classmethod
    def _degenerate(cls, src: np.ndarray, dst: np.ndarray, w: np.ndarray | None) -> str | None:
        return None

    @classmethod
    def sample_ok(cls, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """(B,) mask of the (B, m, 2) minimal samples worth fitting: all of them by default."""
        return np.ones(len(src), dtype=bool)

    @classmethod
    def subset_fitter(cls, src: np.ndarray, dst: np.ndarray) -> object:
        """Precomputation for repeated fits of subsets of `src`, `dst` (see `ransac`)."""
        return _LinearSubsets(cls, src, dst)

    @classmethod
    def _linear_from_moments(cls, css: np.ndarray, csd: np.ndarray) -> np.ndarray | None:
        """The 2 x 2 linear part from the covariances of src (css) and src-dst (csd)."""
        raise NotImplementedError

    @classmethod
    def _fit(cls, src: np.ndarray, dst: np.ndarray, w: np.ndarray | None) -> np.ndarray | str:
        raise NotImplementedError

    @classmethod
    def fit_minimal_batch(cls, src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fit (B, m, 2) minimal samples at once -> (B, 3, 3) matrices and a (B,) valid mask."""
        out = np.zeros((len(src), 3, 3))
        ok = np.zeros(len(src), dtype=bool)
        for i in range(len(src)):
            m = cls._fit(src[i], dst[i], None)
            if not isinstance(m, str) and np.isfinite(m).all():
                out[i] = m
                ok[i] = True
        return out, ok

    @classmethod
    def residuals_batch(cls, matrices: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """Transfer errors of (..., 3, 3) hypotheses on all points -> (..., N) (numba kernel)."""
        from motion4d.geometry._kernels import transfer_err

        m = np.ascontiguousarray(matrices, dtype=np.float64)
        if not m.flags.writeable:  # numba compiles read-only arrays as another signature
            m = m.copy()
        r = transfer_err(m.reshape(-1, 3, 3), np.ascontiguousarray(src), np.ascontiguousarray(dst))
        return r.reshape(*m.shape[:-2], len(src))

    @classmethod
    def _residuals_reference(cls, matrices: np.ndarray, src: np.ndarray, dst: np.ndarray):
        """Readable numpy reference of `residuals_batch`."""
        diff = _apply_matrix(np.asarray(matrices, dtype=np.float64), src) - dst
        with np.errstate(invalid="ignore"):
            r = np.sqrt(np.sum(diff * diff, axis=-1))
        r[~np.isfinite(r)] = np.inf
        return r

    def refine(
        self, src: object, dst: object, *, weights: object | None = None
    ) -> MotionModel | FailedEstimation:
        """Minimise the (weighted) sum of squared transfer errors, starting from this model.

        For the linear models the least-squares estimate is already the
        geometric minimiser, so this is `estimate`; `HomographyModel` overrides
        it with Levenberg-Marquardt iterations.
        """
        s, d = check_pair(src, dst, self.min_samples, f"a {self.name} model")
        w = _check_weights(weights, len(s))
        return self.refine_trusted(s, d, w)

    def refine_trusted(
        self, src: np.ndarray, dst: np.ndarray, w: np.ndarray | None
    ) -> MotionModel | FailedEstimation:
        """Least-squares refit on trusted (validated) inliers; the linear models re-estimate."""
        return self._estimate(src, dst, w)

    # -- use ------------------------------------------------------------------
    def apply(self, points: object) -> np.ndarray:
        """Map points through the transform.

        Parameters
        ----------
        points : array_like of shape (N, 2)

        Returns
        -------
        ndarray of shape (N, 2)
            Points sent to the line at infinity come back as inf.
        """
        p = check_points(points, "points")
        return _apply_matrix(self.matrix, p)

    __call__ = apply

    def residuals(self, src: object, dst: object) -> np.ndarray:
        """Transfer errors ``||T(src_i) - dst_i||`` in pixels.

        Parameters
        ----------
        src, dst : array_like of shape (N, 2)

        Returns
        -------
        ndarray of shape (N,)
        """
        s, d = check_pair(src, dst, 0, f"a {self.name} model")
        return self.residuals_batch(self.matrix, s, d)

    def inverse(self) -> MotionModel:
        """The inverse transform (same model class)."""
        return type(self)(np.linalg.inv(self.matrix))

    def compose(self, other: MotionModel) -> MotionModel:
        """Composition ``self o other``: apply `other` first, then `self`.

        Returns
        -------
        MotionModel
            An instance of the more general of the two classes.
        """
        if not isinstance(other, MotionModel):
            raise TypeError(f"other must be a MotionModel; got {type(other).__name__}")
        cls = type(self) if self._rank >= other._rank else type(other)
        return cls(self.matrix @ other.matrix)

    def __matmul__(self, other: MotionModel) -> MotionModel:
        return self.compose(other)


class _LinearSubsets:
    """Least-squares fits of subsets of fixed correspondences from their moments.

    The linear models (translation to affine) are determined by the first and
    second moments of the selected points, accumulated in one pass; both point
    sets are centred once for conditioning.
    """

    def __init__(self, model_class: type[MotionModel], src: np.ndarray, dst: np.ndarray) -> None:
        self.model_class = model_class
        self.cs = src.mean(axis=0)
        self.cd = dst.mean(axis=0)
        self.src = np.ascontiguousarray(src - self.cs)
        self.dst = np.ascontiguousarray(dst - self.cd)

    def fit(self, select: np.ndarray, model: object = None) -> MotionModel | FailedEstimation:
        from motion4d.geometry._kernels import pair_moments

        select = as_mask(select, len(self.src))
        mom = pair_moments(self.src, self.dst, select)
        n = mom[0]
        if n < self.model_class.min_samples:
            return FailedEstimation("too few points")
        ms = mom[1:3] / n
        md = mom[3:5] / n
        css = np.array([[mom[5], mom[6]], [mom[6], mom[7]]]) / n - np.outer(ms, ms)
        csd = np.array([[mom[8], mom[9]], [mom[10], mom[11]]]) / n - np.outer(ms, md)
        lin = self.model_class._linear_from_moments(css, csd)
        if lin is None or not np.isfinite(lin).all():
            return FailedEstimation("degenerate sample")
        m = np.eye(3)
        m[:2, :2] = lin
        # dst - cd = lin (src - cs) + (md - lin ms)
        m[:2, 2] = md - lin @ ms + self.cd - lin @ self.cs
        return self.model_class.from_trusted(m)

    def fit_batch(self, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`fit` of each row of a (B, k) index array: (B, 3, 3) matrices, (B,) ok."""
        mats = np.zeros((len(indices), 3, 3))
        ok = np.zeros(len(indices), dtype=bool)
        for j, row in enumerate(indices):
            model = self.fit(row)
            if model:
                mats[j], ok[j] = model.matrix, True
        return mats, ok


class TranslationModel(MotionModel):
    """Pure translation ``x -> x + t`` (2 parameters, 1 correspondence)."""

    name = "translation"
    min_samples = 1
    num_params = 2
    _rank = 1

    def _check_structure(self, m: np.ndarray) -> None:
        super()._check_structure(m)
        if np.abs(m[:2, :2] - np.eye(2)).max() > 1e-9:
            raise ValueError("matrix of a translation model must have an identity 2 x 2 block")

    @property
    def params(self) -> np.ndarray:
        """``(tx, ty)``."""
        return self.matrix[:2, 2].copy()

    @classmethod
    def _fit(cls, src, dst, w):
        diff = dst - src
        t = diff.mean(axis=0) if w is None else (w[:, None] * diff).sum(axis=0) / w.sum()
        m = np.eye(3)
        m[:2, 2] = t
        return m

    @classmethod
    def _linear_from_moments(cls, css, csd):
        return np.eye(2)

    @classmethod
    def fit_minimal_batch(cls, src, dst):
        """Minimal translations of (B, 1, 2) samples -> (B, 3, 3) matrices, valid mask."""
        out = np.broadcast_to(np.eye(3), (len(src), 3, 3)).copy()
        out[:, :2, 2] = dst[:, 0] - src[:, 0]
        return out, np.ones(len(src), dtype=bool)


def _complex(p: np.ndarray) -> np.ndarray:
    return p[..., 0] + 1j * p[..., 1]


def _similarity_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Matrices of z -> a z + b for complex arrays a, b of shape (B,)."""
    out = np.zeros((*np.shape(a), 3, 3))
    out[..., 0, 0] = a.real
    out[..., 0, 1] = -a.imag
    out[..., 1, 0] = a.imag
    out[..., 1, 1] = a.real
    out[..., 0, 2] = b.real
    out[..., 1, 2] = b.imag
    out[..., 2, 2] = 1.0
    return out


def _complex_cross(src, dst, w):
    zs, zd = _complex(src), _complex(dst)
    if w is None:
        cs, cd = zs.mean(), zd.mean()
        ww = np.ones(len(zs))
    else:
        cs, cd = (w * zs).sum() / w.sum(), (w * zd).sum() / w.sum()
        ww = w
    ds, dd = zs - cs, zd - cd
    return cs, cd, (ww * np.conj(ds) * dd).sum(), (ww * np.abs(ds) ** 2).sum()


class EuclideanModel(MotionModel):
    """Rotation and translation ``x -> R x + t`` (3 parameters, 2 correspondences).

    Estimated in closed form (the 2D case of Umeyama [3]_ without scale).
    """

    name = "euclidean"
    min_samples = 2
    num_params = 3
    _rank = 2

    def _check_structure(self, m: np.ndarray) -> None:
        super()._check_structure(m)
        r = m[:2, :2]
        if np.abs(r.T @ r - np.eye(2)).max() > 1e-9 or np.linalg.det(r) < 0:
            raise ValueError("matrix of a euclidean model must have a rotation 2 x 2 block")

    @property
    def params(self) -> np.ndarray:
        """``(angle, tx, ty)`` with the angle in radians."""
        m = self.matrix
        return np.array([np.arctan2(m[1, 0], m[0, 0]), m[0, 2], m[1, 2]])

    @classmethod
    def _degenerate(cls, src, dst, w):
        return degenerate_pair(src, dst, w, need_2d=False)

    @classmethod
    def _fit(cls, src, dst, w):
        cs, cd, cross, _ = _complex_cross(src, dst, w)
        n = abs(cross)
        if n == 0.0:
            return "euclidean rotation is undetermined (degenerate data)"
        a = cross / n
        return _similarity_matrix(np.asarray(a), np.asarray(cd - a * cs))

    @classmethod
    def _linear_from_moments(cls, css, csd):
        # sum conj(zs) zd over centred points: real = xu + yv, imag = xv - yu
        cross = complex(csd[0, 0] + csd[1, 1], csd[0, 1] - csd[1, 0])
        if abs(cross) == 0.0:
            return None
        a = cross / abs(cross)
        return np.array([[a.real, -a.imag], [a.imag, a.real]])

    @classmethod
    def fit_minimal_batch(cls, src, dst):
        """Minimal Euclidean fits of (B, 2, 2) samples -> (B, 3, 3) matrices, valid mask."""
        zs, zd = _complex(src), _complex(dst)
        a = (zd[:, 1] - zd[:, 0]) * np.conj(zs[:, 1] - zs[:, 0])
        n = np.abs(a)
        ok = (n > 0.0) & (np.abs(zs[:, 1] - zs[:, 0]) > 0.0)
        a = np.where(ok, a / np.where(ok, n, 1.0), 1.0)
        b = zd.mean(axis=1) - a * zs.mean(axis=1)
        return _similarity_matrix(a, b), ok


class SimilarityModel(MotionModel):
    """Rotation, isotropic scale and translation (metric; 4 parameters, 2 correspondences).

    Estimated in closed form (Umeyama [3]_, written with complex numbers).
    """

    name = "similarity"
    min_samples = 2
    num_params = 4
    _rank = 3

    def _check_structure(self, m: np.ndarray) -> None:
        super()._check_structure(m)
        a = m[:2, :2]
        tol = 1e-9 * max(1.0, float(np.abs(a).max()))
        if abs(a[0, 0] - a[1, 1]) > tol or abs(a[0, 1] + a[1, 0]) > tol:
            raise ValueError("matrix of a similarity model must have a scaled rotation 2 x 2 block")

    @property
    def params(self) -> np.ndarray:
        """``(scale, angle, tx, ty)``."""
        m = self.matrix
        return np.array(
            [np.hypot(m[0, 0], m[1, 0]), np.arctan2(m[1, 0], m[0, 0]), m[0, 2], m[1, 2]]
        )

    @classmethod
    def _degenerate(cls, src, dst, w):
        return degenerate_pair(src, dst, w, need_2d=False)

    @classmethod
    def _fit(cls, src, dst, w):
        cs, cd, cross, var = _complex_cross(src, dst, w)
        a = cross / var
        return _similarity_matrix(np.asarray(a), np.asarray(cd - a * cs))

    @classmethod
    def _linear_from_moments(cls, css, csd):
        var = css[0, 0] + css[1, 1]
        if var <= 0.0:
            return None
        a = complex(csd[0, 0] + csd[1, 1], csd[0, 1] - csd[1, 0]) / var
        return np.array([[a.real, -a.imag], [a.imag, a.real]])

    @classmethod
    def fit_minimal_batch(cls, src, dst):
        """Minimal similarities of (B, 2, 2) samples -> (B, 3, 3) matrices, valid mask."""
        zs, zd = _complex(src), _complex(dst)
        ds = zs[:, 1] - zs[:, 0]
        dd = zd[:, 1] - zd[:, 0]
        ok = (np.abs(ds) > 0.0) & (np.abs(dd) > 0.0)
        a = np.where(ok, dd / np.where(ok, ds, 1.0), 1.0)
        b = zd[:, 0] - a * zs[:, 0]
        return _similarity_matrix(a, b), ok


class AffineModel(MotionModel):
    """General affine map ``x -> A x + t`` (6 parameters, 3 non-collinear correspondences)."""

    name = "affine"
    min_samples = 3
    num_params = 6
    _rank = 4

    @property
    def params(self) -> np.ndarray:
        """``(a11, a12, tx, a21, a22, ty)``."""
        return self.matrix[:2].reshape(-1).copy()

    @classmethod
    def _degenerate(cls, src, dst, w):
        return degenerate_pair(src, dst, w, need_2d=True)

    @classmethod
    def _fit(cls, src, dst, w):
        # Centre for conditioning, then solve the 2 x 2 normal equations.
        if w is None:
            cs, cd = src.mean(axis=0), dst.mean(axis=0)
            xs, xd = src - cs, dst - cd
        else:
            cs = (w[:, None] * src).sum(axis=0) / w.sum()
            cd = (w[:, None] * dst).sum(axis=0) / w.sum()
            sw = np.sqrt(w)[:, None]
            xs, xd = sw * (src - cs), sw * (dst - cd)
        sol, _, rank, _ = np.linalg.lstsq(xs, xd, rcond=None)
        if rank < 2:
            return "src points are collinear"
        m = np.eye(3)
        m[:2, :2] = sol.T
        m[:2, 2] = cd - sol.T @ cs
        return m

    @classmethod
    def _linear_from_moments(cls, css, csd):
        det = css[0, 0] * css[1, 1] - css[0, 1] * css[1, 0]
        if det <= 1e-12 * max(css[0, 0] * css[1, 1], 1e-300):
            return None
        # A = csd^T css^-1
        return csd.T @ np.linalg.inv(css)

    @classmethod
    def fit_minimal_batch(cls, src, dst):
        """Minimal affine maps of (B, 3, 2) samples -> (B, 3, 3) matrices, valid mask."""
        e1 = src[:, 1] - src[:, 0]
        e2 = src[:, 2] - src[:, 0]
        f1 = dst[:, 1] - dst[:, 0]
        f2 = dst[:, 2] - dst[:, 0]
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        detd = f1[:, 0] * f2[:, 1] - f1[:, 1] * f2[:, 0]
        scale_s = np.maximum(np.sum(e1 * e1, 1), np.sum(e2 * e2, 1))
        scale_d = np.maximum(np.sum(f1 * f1, 1), np.sum(f2 * f2, 1))
        ok = (np.abs(det) > 1e-12 * scale_s) & (np.abs(detd) > 1e-12 * scale_d)
        safe = np.where(ok, det, 1.0)
        # A [e1 e2] = [f1 f2]  ->  A = [f1 f2] [e1 e2]^-1
        inv = (
            np.stack([np.stack([e2[:, 1], -e2[:, 0]], -1), np.stack([-e1[:, 1], e1[:, 0]], -1)], -2)
            / safe[:, None, None]
        )
        f = np.stack([f1, f2], axis=-1)
        a = f @ inv
        out = np.zeros((len(src), 3, 3))
        out[:, :2, :2] = a
        out[:, :2, 2] = dst[:, 0] - np.einsum("bij,bj->bi", a, src[:, 0])
        out[:, 2, 2] = 1.0
        return out, ok


def _dlt_rows(s: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The 2N x 9 DLT system of x' = H x for (..., N, 2) normalised points."""
    x, y = s[..., 0], s[..., 1]
    u, v = d[..., 0], d[..., 1]
    one = np.ones_like(x)
    zero = np.zeros_like(x)
    r1 = np.stack([-x, -y, -one, zero, zero, zero, u * x, u * y, u], axis=-1)
    r2 = np.stack([zero, zero, zero, -x, -y, -one, v * x, v * y, v], axis=-1)
    return np.concatenate([r1, r2], axis=-2)


def _orientation(p: np.ndarray, i: int, j: int, k: int) -> np.ndarray:
    a = p[:, j] - p[:, i]
    b = p[:, k] - p[:, i]
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


class _DltMoments:
    """Normalized DLT of subsets of fixed correspondences (LO-RANSAC's inner fits).

    All points are normalised once (Hartley [2]_); ``fit(mask)`` accumulates the
    normal matrix ``A^T A`` of the selected points and takes the eigenvector of
    its smallest eigenvalue (one compiled kernel, `_kernels.dlt_fit`).
    """

    def __init__(self, src: np.ndarray, dst: np.ndarray) -> None:
        from motion4d.geometry._kernels import hartley_pair

        self.sn, self.dn, self.ts, td = hartley_pair(src, dst)
        self.td_inv = np.linalg.inv(td)

    def fit(self, select: np.ndarray, model: object = None) -> HomographyModel | FailedEstimation:
        from motion4d.geometry._kernels import dlt_fit

        m, ok = dlt_fit(self.sn, self.dn, as_indices(select), self.ts, self.td_inv)
        if not ok:
            return FailedEstimation("degenerate sample")
        return HomographyModel.from_trusted(m)

    def fit_batch(self, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`fit` of each row of a (B, k) index array: (B, 3, 3) matrices, (B,) ok."""
        from motion4d.geometry._kernels import dlt_fit_batch

        return dlt_fit_batch(
            self.sn, self.dn, np.ascontiguousarray(indices, dtype=np.int64), self.ts, self.td_inv
        )


class HomographyModel(MotionModel):
    """Projective homography (8 parameters, 4 correspondences, no 3 collinear).

    Estimated by the normalized direct linear transform (Hartley [2]_, [4]_): both
    point sets are moved to zero mean and mean distance sqrt(2), the 2N x 9 DLT
    system is solved by SVD and the result denormalised. `refine` then minimises
    the transfer error with Levenberg-Marquardt.
    """

    name = "homography"
    min_samples = 4
    num_params = 8
    _rank = 5

    @staticmethod
    def _canonical(m: np.ndarray) -> np.ndarray:
        if abs(m[2, 2]) > 1e-12 * np.abs(m).max():
            return m / m[2, 2]
        return m / np.linalg.norm(m)

    def _check_structure(self, m: np.ndarray) -> None:
        sv = np.linalg.svd(m, compute_uv=False)
        if sv[-1] <= 1e-12 * sv[0]:
            raise ValueError("matrix of a homography model must be invertible")

    @property
    def params(self) -> np.ndarray:
        """The 8 entries ``h11 .. h32`` (``h33 = 1``)."""
        return self.matrix.reshape(-1)[:8].copy()

    @classmethod
    def _degenerate(cls, src, dst, w):
        return degenerate_pair(src, dst, w, need_2d=True)

    @classmethod
    def _fit(cls, src, dst, w):
        return cls._dlt(src, dst, w)

    @classmethod
    def _dlt(cls, src, dst, w):
        sn, dn, ts, td = hartley_normalized(src, dst)
        a = _dlt_rows(sn, dn)
        if w is not None:
            sw = np.sqrt(np.concatenate([w, w]))
            a = a * sw[:, None]
        _, sv, vt = np.linalg.svd(a, full_matrices=len(a) < 9)
        h = vt[-1]
        if sv[7] <= 1e-8 * sv[0]:
            return "homography is undetermined (collinear or repeated points)"
        hn = h.reshape(3, 3)
        return np.linalg.inv(td) @ hn @ ts

    @classmethod
    def subset_fitter(cls, src: np.ndarray, dst: np.ndarray) -> _DltMoments:
        """Normalised DLT moments of all points, for repeated subset fits (LO-RANSAC)."""
        return _DltMoments(src, dst)

    @classmethod
    def fit_minimal_batch(cls, src, dst):
        """Normalized 4-point DLT of (B, 4, 2) samples (numba kernel)."""
        from motion4d.geometry._kernels import homography_minimal

        return homography_minimal(np.ascontiguousarray(src), np.ascontiguousarray(dst))

    @classmethod
    def _fit_minimal_reference(cls, src, dst):
        """Readable numpy reference of `fit_minimal_batch` (batched SVD)."""
        sn, dn, ts, td = hartley_normalized(src, dst)
        a = _dlt_rows(sn, dn)
        _, sv, vt = np.linalg.svd(a)
        h = vt[:, -1].reshape(-1, 3, 3)
        ok = sv[:, 7] > 1e-8 * sv[:, 0]
        out = np.linalg.solve(td, h @ ts)
        out = out / np.where(np.abs(out[:, 2:, 2:]) > 1e-300, out[:, 2:, 2:], 1.0)
        return out, ok & np.isfinite(out).all(axis=(1, 2))

    @classmethod
    def sample_ok(cls, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """Reject minimal samples with 3 collinear points or inconsistent orientation.

        A homography of points in front of the line at infinity preserves (or
        reverses) the orientation of every triangle at once (numba kernel).
        """
        from motion4d.geometry._kernels import orientation_ok

        return orientation_ok(np.ascontiguousarray(src), np.ascontiguousarray(dst))

    @classmethod
    def _sample_ok_reference(cls, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """Readable numpy reference of `sample_ok`."""
        ok = np.ones(len(src), dtype=bool)
        sign = None
        for i, j, k in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
            os_ = _orientation(src, i, j, k)
            od = _orientation(dst, i, j, k)
            ok &= (os_ != 0.0) & (od != 0.0)
            s = np.sign(os_) * np.sign(od)
            if sign is None:
                sign = s
            else:
                ok &= s == sign
        return ok

    def refine_trusted(self, src, dst, w, *, num_iter: int = 10, tolerance: float = 1e-8):
        """Levenberg-Marquardt on the weighted squared transfer errors (normalised coordinates)."""
        from motion4d.geometry._kernels import hartley_pair, homography_lm

        msg = self._degenerate(src, dst, w)
        if msg is not None:
            return FailedEstimation(msg)
        sn, dn, ts, td = hartley_pair(src, dst)
        h = (td @ self.matrix @ np.linalg.inv(ts)).reshape(-1)
        h /= np.linalg.norm(h)
        ww = np.ones(len(src)) if w is None else np.ascontiguousarray(w, dtype=np.float64)
        # the whole damped Gauss-Newton loop is one compiled call (_kernels.homography_lm)
        h = homography_lm(h, sn, dn, ww, int(num_iter), tolerance)
        m = np.linalg.inv(td) @ h.reshape(3, 3) @ ts
        try:
            return HomographyModel(m)
        except ValueError as err:
            return FailedEstimation(f"degenerate data: {err}")


MODELS: Registry[type[MotionModel]] = Registry("motion model")
"""The 2D motion models by name, fewest degrees of freedom first (CLI and benchmarks)."""
for _cls in (TranslationModel, EuclideanModel, SimilarityModel, AffineModel, HomographyModel):
    MODELS.register(_cls.name, _cls, summary=(_cls.__doc__ or "").strip().splitlines()[0])
del _cls


def get_model(name: str) -> type[MotionModel]:
    """Return the motion model class registered under `name` (see `MODELS`).

    Raises
    ------
    ValueError
        If `name` is not a registered model (the `Registry` message).
    """
    return MODELS.get(name).function
