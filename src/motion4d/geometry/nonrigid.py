"""Non-rigid structure from motion with a linear shape basis (orthographic camera).

Bregler, Hertzmann and Biermann [1]_ model a deforming shape as S_f = sum_k c_fk B_k
(K basis shapes B_k, 3 x N) seen by an orthographic camera R_f (2 x 3, orthonormal
rows), so the centered tracks W = [c_f1 R_f ... c_fK R_f]_f [B_1; ...; B_K] have rank
<= 3K. Torresani, Yang, Alexander and Bregler [2]_ estimate the three factors by
alternating least squares; the motion step here is the metric projection of Paladini
et al. [3]_ (unconstrained motion, then the nearest [c_1 R ... c_K R] per frame).

References
----------
.. [1] C. Bregler, A. Hertzmann and H. Biermann, "Recovering Non-Rigid 3D Shape from
   Image Streams", CVPR 2000.
.. [2] L. Torresani, D. Yang, E. Alexander and C. Bregler, "Tracking and Modeling
   Non-Rigid Objects with Rank Constraints", CVPR 2001; L. Torresani, A. Hertzmann and
   C. Bregler, "Nonrigid Structure-from-Motion: Estimating Shape and Motion with
   Hierarchical Priors", TPAMI 30(5), 2008.
.. [3] M. Paladini et al., "Factorization for Non-Rigid and Articulated Structure using
   Metric Projections", CVPR 2009.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion4d._validate import check_int
from motion4d.geometry.factorization import tomasi_kanade

__all__ = ["NonRigidFactorization", "nonrigid_factorization", "select_num_bases"]


@dataclass(frozen=True)
class NonRigidFactorization:
    """Shape-basis factorization W ~ (C kron R) B + t 1^T.

    Parameters
    ----------
    rotations : ndarray of shape (F, 2, 3)
        Orthographic camera rows R_f of each frame.
    coefficients : ndarray of shape (F, K)
        Basis weights c_fk.
    bases : ndarray of shape (K, 3, N)
        Basis shapes B_k.
    translation : ndarray of shape (2F,)
        Image translations (row means).
    residual : float
        RMS reprojection error per coordinate.
    num_iter : int
        Alternations run.
    message : str
        Empty on success.
    """

    rotations: np.ndarray
    coefficients: np.ndarray
    bases: np.ndarray
    translation: np.ndarray
    residual: float
    num_iter: int
    message: str = ""

    def __bool__(self) -> bool:
        return not self.message

    def shapes(self) -> np.ndarray:
        """Per-frame 3D shapes S_f = sum_k c_fk B_k, shape (F, 3, N)."""
        return np.einsum("fk,kin->fin", self.coefficients, self.bases)

    def reproject(self) -> np.ndarray:
        """Fitted measurement matrix, shape (2F, N)."""
        proj = np.einsum("fij,fjn->fin", self.rotations, self.shapes())
        return proj.reshape(-1, proj.shape[-1]) + self.translation[:, None]


def _procrustes_rows(a: np.ndarray) -> np.ndarray:
    """Nearest 2 x 3 matrix with orthonormal rows to `a` (maximises tr(R a^T))."""
    u, _, vt = np.linalg.svd(a, full_matrices=False)
    return u @ vt


def select_num_bases(w: np.ndarray, *, max_bases: int = 5, threshold: float = 1e-3) -> int:
    """Smallest K whose rank-3K approximation leaves sigma_(3K+1) / sigma_1 < `threshold`.

    Parameters
    ----------
    w : ndarray of shape (2F, N)
        Complete tracks (centered here).
    max_bases : int, default 5
        Largest K considered.
    threshold : float, default 1e-3
        Relative singular value that counts as noise.

    Returns
    -------
    int
        K in [1, max_bases].
    """
    arr = np.asarray(w, dtype=np.float64)
    if arr.ndim != 2 or not np.isfinite(arr).all():
        raise ValueError(f"W must be a complete, finite (2F, N) array; got shape {arr.shape}")
    sv = np.linalg.svd(arr - arr.mean(axis=1, keepdims=True), compute_uv=False)
    for k in range(1, int(max_bases) + 1):
        if 3 * k >= len(sv) or sv[3 * k] < threshold * sv[0]:
            return k
    return int(max_bases)


def _project_motion(mu: np.ndarray, k: int, iters: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Nearest [c_1 R ... c_K R] (R with orthonormal rows) to each frame's 2 x 3K block.

    |M_fk - c_k R|^2 = |M_fk|^2 - 2 c_k tr(R^T M_fk) + 2 c_k^2, so given R the best
    c_k = tr(R^T M_fk) / 2 and given c the best R is the orthogonal Procrustes solution
    U V^T of sum_k c_k M_fk (exact here, unlike fitting R against the data).
    """
    f = mu.shape[0] // 2
    blocks = mu.reshape(f, 2, k, 3).transpose(0, 2, 1, 3)  # (F, K, 2, 3)
    u, _, vt = np.linalg.svd(blocks[:, 0], full_matrices=False)
    rot = u @ vt
    for _ in range(iters):
        coef = np.einsum("fkij,fij->fk", blocks, rot) / 2.0
        u, _, vt = np.linalg.svd(np.einsum("fk,fkij->fij", coef, blocks), full_matrices=False)
        rot = u @ vt
    coef = np.einsum("fkij,fij->fk", blocks, rot) / 2.0
    return coef, rot


def _motion(coef: np.ndarray, rot: np.ndarray) -> np.ndarray:
    f, k = coef.shape
    return np.einsum("fk,fij->fikj", coef, rot).reshape(2 * f, 3 * k)


def nonrigid_factorization(
    w: np.ndarray,
    num_bases: int,
    *,
    num_iter: int = 2000,
    tol: float = 1e-9,
    rng: int | np.random.Generator | None = 0,
) -> NonRigidFactorization:
    """Non-rigid shape-basis factorization of complete orthographic tracks [1]_ [2]_ [3]_.

    The model of [1]_, W_c = M B with M_f = [c_f1 R_f ... c_fK R_f], is fitted by
    alternation [2]_ in the metric-projection form of Paladini et al. [3]_: bases by
    linear least squares B = M^+ W_c, the unconstrained motion W_c B^+, then each
    frame's 2 x 3K block is projected onto the motion manifold (`_project_motion`:
    coefficients and Procrustes rotation). Rotations start from the rigid
    Tomasi-Kanade solution, coefficients at (1, small random values). It stops when
    the relative decrease of the RMS residual falls below `tol`.

    Parameters
    ----------
    w : ndarray of shape (2F, N)
        Complete tracks (rows x1, y1, x2, y2, ...).
    num_bases : int
        Number K of basis shapes (1 is rigid); see `select_num_bases`.
    num_iter : int, default 2000
        Maximum alternations.
    tol : float, default 1e-9
        Relative decrease of the residual that stops the alternation.
    rng : int, Generator or None, default 0
        Source of the initial coefficients of bases 2..K.

    Returns
    -------
    NonRigidFactorization
        The factors are unique only up to an invertible K x K mixing of the bases
        (and a global rotation); the per-frame shapes `shapes()` are what is compared.
        Falsy when the iteration limit was reached.

    Raises
    ------
    ValueError
        If `w` is incomplete or too small for 3K bases.
    """
    arr = np.asarray(w, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] < 4 or arr.shape[0] % 2 or not np.isfinite(arr).all():
        raise ValueError(f"W must be a complete, finite (2F, N) array with F >= 2; got {arr.shape}")
    k = check_int(num_bases, "num_bases", minimum=1)
    f, n = arr.shape[0] // 2, arr.shape[1]
    if 3 * k > min(2 * f, n):
        raise ValueError(f"num_bases {k} needs 3K <= min(2F, N) = {min(2 * f, n)}")
    gen = np.random.default_rng(rng)
    t = arr.mean(axis=1)
    wc = arr - t[:, None]
    rigid = tomasi_kanade(arr)
    rot = np.stack([_procrustes_rows(rigid.motion[2 * i : 2 * i + 2]) for i in range(f)])
    coef = np.zeros((f, k))
    coef[:, 0] = 1.0
    if k > 1:
        coef[:, 1:] = 0.1 * gen.normal(size=(f, k - 1))
    scale = float(np.sqrt(np.mean(wc**2))) + 1e-300
    prev = np.inf
    msg = "iteration limit reached"
    it = 0
    for it in range(1, int(num_iter) + 1):
        m = _motion(coef, rot)
        b = np.linalg.lstsq(m, wc, rcond=None)[0]
        mu = np.linalg.lstsq(b.T, wc.T, rcond=None)[0].T
        coef, rot = _project_motion(mu, k)
        m = _motion(coef, rot)
        b = np.linalg.lstsq(m, wc, rcond=None)[0]
        err = float(np.sqrt(np.mean((m @ b - wc) ** 2)))
        if (it > 1 and prev - err <= tol * prev) or err <= 1e-13 * scale:
            msg = ""
            break
        prev = err
    bases = b.reshape(k, 3, n)
    return NonRigidFactorization(rot, coef, bases, t, err, it, msg)
