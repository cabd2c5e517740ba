"""Non-rigid structure from motion with a linear shape basis (orthographic camera).

Bregler, Hertzmann and Biermann [1]_ model a deforming shape as S_f = sum_k c_fk B_k
(K basis shapes B_k, 3 x N) seen by an orthographic camera R_f (2 x 3, orthonormal
rows), so the centered tracks W = [c_f1 R_f ... c_fK R_f]_f [B_1; ...; B_K] have rank
<= 3K. Torresani, Yang, Alexander and Bregler [2]_ estimate the three factors by
alternating least squares (tri-linear optimisation): bases given motion, coefficients
given rotations and bases, rotations given the rest.

References
----------
.. [1] C. Bregler, A. Hertzmann and H. Biermann, "Recovering Non-Rigid 3D Shape from
   Image Streams", CVPR 2000.
.. [2] L. Torresani, D. Yang, E. Alexander and C. Bregler, "Tracking and Modeling
   Non-Rigid Objects with Rank Constraints", CVPR 2001; L. Torresani, A. Hertzmann and
   C. Bregler, "Nonrigid Structure-from-Motion: Estimating Shape and Motion with
   Hierarchical Priors", TPAMI 30(5), 2008.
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


def _update_rotations(
    q: np.ndarray, wc: np.ndarray, shapes: np.ndarray, steps: int = 3
) -> np.ndarray:
    """Gauss-Newton steps on SO(3) for min_Q |W_f - (Q S_f)[:2]|^2, all frames at once.

    With Q <- exp([w]x) Q, (w x v) restricted to the first two rows is
    [[0, v3, -v2], [-v3, 0, v1]] w for v = Q s_p; the 3 x 3 normal equations of each
    frame are solved and the step applied with Rodrigues' formula.
    """
    from motion4d.geometry.rotations import so3_exp

    for _ in range(steps):
        v = np.einsum("fij,fjn->fin", q, shapes)  # (F, 3, N)
        r = wc - v[:, :2]
        zero = np.zeros_like(v[:, 0])
        j0 = np.stack([zero, v[:, 2], -v[:, 1]], axis=-1)  # (F, N, 3)
        j1 = np.stack([-v[:, 2], zero, v[:, 0]], axis=-1)
        a = np.einsum("fni,fnj->fij", j0, j0) + np.einsum("fni,fnj->fij", j1, j1)
        b = np.einsum("fni,fn->fi", j0, r[:, 0]) + np.einsum("fni,fn->fi", j1, r[:, 1])
        a += 1e-12 * np.trace(a, axis1=1, axis2=2)[:, None, None] * np.eye(3)
        step = np.linalg.solve(a, b[..., None])[..., 0]
        q = np.stack([so3_exp(wf) for wf in step]) @ q
    return q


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


def nonrigid_factorization(
    w: np.ndarray,
    num_bases: int,
    *,
    num_iter: int = 300,
    tol: float = 1e-10,
    rng: int | np.random.Generator | None = 0,
) -> NonRigidFactorization:
    """Non-rigid shape-basis factorization of complete orthographic tracks [1]_ [2]_.

    Rotations start from the rigid Tomasi-Kanade solution, the first basis from its
    shape (coefficient 1) and the others from small random coefficients; then the
    alternation of [2]_ runs until the relative decrease of the squared residual is
    below `tol`: bases by linear least squares on the stacked motion
    [c_f1 R_f ... c_fK R_f], each frame's coefficients by least squares on
    [R_f B_1 ... R_f B_K], each frame's rotation by Gauss-Newton steps on SO(3)
    against S_f = sum_k c_fk B_k (the 2 x 3 orthonormal-rows Procrustes problem has no
    closed form).

    Parameters
    ----------
    w : ndarray of shape (2F, N)
        Complete tracks (rows x1, y1, x2, y2, ...).
    num_bases : int
        Number K of basis shapes (1 is rigid); see `select_num_bases`.
    num_iter : int, default 300
        Maximum alternations.
    tol : float, default 1e-10
        Relative decrease that stops the alternation.
    rng : int, Generator or None, default 0
        Source of the initial coefficients of bases 2..K.

    Returns
    -------
    NonRigidFactorization
        The factors are unique only up to an invertible K x K mixing of the bases
        (and a global rotation); the per-frame shapes `shapes()` are what is compared.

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
    wc = (arr - t[:, None]).reshape(f, 2, n)
    rigid = tomasi_kanade(arr)
    rot = np.stack([_procrustes_rows(rigid.motion[2 * i : 2 * i + 2]) for i in range(f)])
    full = np.concatenate([rot, np.cross(rot[:, 0], rot[:, 1])[:, None]], axis=1)
    coef = np.zeros((f, k))
    coef[:, 0] = 1.0
    if k > 1:
        coef[:, 1:] = 0.1 * gen.normal(size=(f, k - 1))
    bases = np.zeros((k, 3, n))
    bases[0] = rigid.shape
    prev = np.inf
    it = 0
    total = float(np.sum(wc**2))
    for it in range(1, int(num_iter) + 1):
        # bases given rotations and coefficients
        m = np.einsum("fk,fij->fikj", coef, rot).reshape(2 * f, 3 * k)
        bases = np.linalg.lstsq(m, wc.reshape(2 * f, n), rcond=None)[0].reshape(k, 3, n)
        # coefficients given rotations and bases: wc_f = sum_k c_fk (R_f B_k)
        rb = np.einsum("fij,kjn->fkin", rot, bases).reshape(f, k, 2 * n)
        for i in range(f):
            coef[i] = np.linalg.lstsq(rb[i].T, wc[i].ravel(), rcond=None)[0]
        # rotations given coefficients and bases (orthogonal Procrustes)
        shapes = np.einsum("fk,kin->fin", coef, bases)
        full = _update_rotations(full, wc, shapes)
        rot = full[:, :2]
        err = float(np.sum((np.einsum("fij,fjn->fin", rot, shapes) - wc) ** 2))
        if (it > 1 and prev - err <= tol * prev) or err <= 1e-26 * total:
            prev = err
            break
        prev = err
    res = float(np.sqrt(prev / arr.size))
    return NonRigidFactorization(rot, coef, bases, t, res, it)
