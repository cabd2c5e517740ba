"""Robust estimation: RANSAC, MSAC scoring, LO-RANSAC and sequential multi-model RANSAC.

`ransac` works with any model class that implements the `RansacModel` protocol: every
2D motion model of `motion4d.geometry.motion_models` and
`motion4d.geometry.twoview.FundamentalModel`. To add a model, implement the members of
`RansacModel` (and `SubsetFitter` for its least-squares refits); nothing else is looked up.

References
----------
.. [1] M. A. Fischler, R. C. Bolles, "Random sample consensus: a paradigm for model
   fitting with applications to image analysis and automated cartography",
   Communications of the ACM 24(6), 1981.
.. [2] P. H. S. Torr, A. Zisserman, "MLESAC: A new robust estimator with application
   to estimating image geometry", CVIU 78(1), 2000 (the MSAC truncated quadratic cost).
.. [3] O. Chum, J. Matas, J. Kittler, "Locally optimized RANSAC", DAGM 2003.
.. [4] K. Lebeda, J. Matas, O. Chum, "Fixing the locally optimized RANSAC", BMVC 2012.
.. [5] V. Rabaud, the motion report of the project, section 4.2.2 (sequential
   RANSAC for motion segmentation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from motion4d._validate import check_points, check_positive

__all__ = [
    "MultiModelResult",
    "RansacModel",
    "RansacResult",
    "SubsetFitter",
    "adaptive_num_iterations",
    "lo_ransac",
    "ransac",
    "sequential_ransac",
]


@runtime_checkable
class SubsetFitter(Protocol):
    """Least-squares fits of subsets of fixed correspondences (`RansacModel.subset_fitter`)."""

    def fit(self, select: np.ndarray, model: object = None) -> Any:
        """The model of the points selected by a bool mask or an index array.

        Returns a model (truthy) or a falsy `FailedEstimation` when the subset is
        degenerate.
        """
        ...

    def fit_batch(self, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`fit` of each row of a (B, k) index array: (B, 3, 3) matrices and a (B,) ok mask."""
        ...


@runtime_checkable
class RansacModel(Protocol):
    """The contract between `ransac` and a model class (a 3 x 3 matrix model).

    Attributes
    ----------
    min_samples : int
        The size m of a minimal sample.
    matrix : ndarray of shape (3, 3)
        The model's matrix (instances).

    Notes
    -----
    ``Model(matrix)`` must validate a matrix and raise ValueError when it is not a valid
    model; `from_trusted` wraps a solver's matrix without that check.
    """

    min_samples: ClassVar[int]
    matrix: np.ndarray

    @classmethod
    def fit_minimal_batch(cls, src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fit (B, m, 2) minimal samples at once -> (B, 3, 3) matrices, (B,) valid mask."""
        ...

    @classmethod
    def residuals_batch(cls, matrices: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """Residuals in pixels of (..., 3, 3) hypotheses on (N, 2) points -> (..., N)."""
        ...

    @classmethod
    def sample_ok(cls, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """(B,) mask of the (B, m, 2) minimal samples worth fitting (degenerate ones False)."""
        ...

    @classmethod
    def subset_fitter(cls, src: np.ndarray, dst: np.ndarray) -> SubsetFitter:
        """Precomputation for repeated least-squares fits of subsets (local optimisation)."""
        ...

    @classmethod
    def from_trusted(cls, matrix: np.ndarray) -> RansacModel:
        """The model of a solver's matrix, without re-validation."""
        ...

    def refine_trusted(self, src: np.ndarray, dst: np.ndarray, w: np.ndarray | None) -> Any:
        """Geometric refinement on (validated) inliers: a model or a falsy failure."""
        ...


@dataclass(frozen=True)
class RansacResult:
    """Outcome of `ransac`; falsy (with `message`) when no model was found.

    Attributes
    ----------
    model : model instance or None
        The best model, refitted on its inliers.
    inliers : ndarray of shape (N,), bool
        Points whose residual under `model` is below the threshold.
    num_iter : int
        Number of hypotheses drawn.
    cost : float
        MSAC cost ``sum_i min(r_i^2, threshold^2)`` of `model` (or minus the inlier
        count when ``scoring="ransac"``).
    rmse : float
        Root-mean-square residual of the inliers (pixels).
    message : str
        Empty on success, the reason otherwise.
    """

    model: Any
    inliers: np.ndarray
    num_iter: int
    cost: float
    rmse: float
    message: str = ""

    def __bool__(self) -> bool:
        return self.model is not None

    @property
    def inlier_indices(self) -> np.ndarray:
        """Indices of the inliers, (K,) int64."""
        return np.flatnonzero(self.inliers).astype(np.int64)

    @property
    def num_inliers(self) -> int:
        """Number of inliers."""
        return int(self.inliers.sum())


@dataclass(frozen=True)
class MultiModelResult:
    """Outcome of `sequential_ransac`; falsy when not even one model was found.

    Attributes
    ----------
    models : list
        Models in the order they were found (largest support first).
    inliers : list of ndarray of int64
        Indices (into the input points) of each model's inliers; disjoint.
    labels : ndarray of shape (N,), int64
        Index of the model of each point, -1 for outliers.
    message : str
        Why the search stopped.
    """

    models: list = field(default_factory=list)
    inliers: list = field(default_factory=list)
    labels: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    message: str = ""

    def __bool__(self) -> bool:
        return len(self.models) > 0

    def __len__(self) -> int:
        return len(self.models)


def adaptive_num_iterations(
    inlier_ratio: float, sample_size: int, *, confidence: float = 0.99
) -> float:
    """Number of samples needed to draw one all-inlier sample with probability `confidence`.

    Returns
    -------
    float
        ``log(1 - p) / log(1 - w^m)`` ([1]_), inf when ``w = 0`` and 0 when ``w = 1``.
    """
    w = float(inlier_ratio)
    if w <= 0.0:
        return math.inf
    pm = w**sample_size
    if pm >= 1.0:
        return 0.0
    denom = math.log1p(-pm)
    if denom == 0.0:
        return math.inf
    return math.log1p(-confidence) / denom


def _cost(res: np.ndarray, thr2: float, scoring: str) -> np.ndarray:
    r2 = res * res
    if scoring == "msac":
        return np.minimum(r2, thr2).sum(axis=-1)
    return -(r2 <= thr2).sum(axis=-1).astype(np.float64)


def _draw_samples(rng: np.random.Generator, n: int, m: int, count: int) -> np.ndarray:
    """Draw `count` samples of `m` distinct indices in [0, n)."""
    if m * m > n:
        # a repeated index is likely (birthday bound m^2 / 2n): the m smallest of n
        # random keys per row are a uniform m-subset, with no redraw rounds
        return np.argpartition(rng.random((count, n)), m - 1, axis=1)[:, :m]
    idx = rng.integers(0, n, size=(count, m))
    if m > 1:
        for _ in range(100):
            srt = np.sort(idx, axis=1)
            dup = (srt[:, 1:] == srt[:, :-1]).any(axis=1)
            if not dup.any():
                break
            idx[dup] = rng.integers(0, n, size=(int(dup.sum()), m))
        else:
            for i in np.flatnonzero(dup):
                idx[i] = rng.choice(n, size=m, replace=False)
    return idx


class _Scorer:
    """Residuals and costs of models on the full data."""

    def __init__(self, model_class, src, dst, threshold, scoring):
        self.model_class = model_class
        self.src = src
        self.dst = dst
        self.thr2 = threshold * threshold
        self.scoring = scoring
        self.prepared = model_class.subset_fitter(src, dst)

    def fit(self, select: np.ndarray, model=None):
        """Least-squares model of the points selected by a bool mask or an index array."""
        return self.prepared.fit(select)

    def residuals(self, model) -> np.ndarray:
        return self.model_class.residuals_batch(model.matrix, self.src, self.dst)

    def cost(self, res: np.ndarray) -> float:
        return float(_cost(res, self.thr2, self.scoring))


def _local_optimization(
    model, res, scorer: _Scorer, rng, *, num_inner: int, num_steps: int, multiplier: float
):
    """LO-RANSAC's local optimisation: inner RANSAC with iterated least squares [3]_.

    Starting from the so-far-best model, draw `num_inner` non-minimal samples
    from its inliers and fit each by least squares; the best of them (MSAC cost,
    all scored in one batched pass) is followed by least squares iterated on the
    inliers of a threshold decreasing from ``multiplier * threshold`` to
    `threshold` in `num_steps` steps (Chum et al. iterate every inner sample; one
    chain from the best keeps the cost of the step near that of a few fits, and
    measured the same accuracy, benchmarks/RESULTS.md). The best model is returned.
    """
    cls = scorer.model_class
    thr2 = scorer.thr2
    m = cls.min_samples
    best_model, best_res = model, res
    best_cost = scorer.cost(res)

    def consider(cand):
        nonlocal best_model, best_res, best_cost
        if not cand:
            return None
        r = scorer.residuals(cand)
        c = scorer.cost(r)
        if c < best_cost:
            best_model, best_res, best_cost = cand, r, c
        return r

    def iterate(cand, r):
        previous = None
        for k in range(num_steps):
            if r is None:
                return
            t2 = thr2 * (multiplier - (multiplier - 1.0) * k / max(num_steps - 1, 1)) ** 2
            inl = r * r <= t2
            if inl.sum() < m or (previous is not None and np.array_equal(inl, previous)):
                return
            previous = inl
            cand = scorer.fit(inl)
            r = consider(cand)

    # Simple LO: least squares on all inliers, then the iterative scheme.
    inl = np.flatnonzero(res * res <= thr2)
    if len(inl) > m:
        cand = scorer.fit(inl)
        iterate(cand, consider(cand))
    inl = np.flatnonzero(best_res * best_res <= thr2)
    sample_size = min(len(inl) // 2, 7 * m)
    if sample_size > m and num_inner > 0:
        # the inner samples are fitted in one call and scored together (one batched
        # residual pass); the iterated least squares then starts from the best of them
        idx = _draw_samples(rng, len(inl), sample_size, num_inner)
        mats, ok = scorer.prepared.fit_batch(inl[idx])
        if ok.any():
            mats = mats[ok]
            res_all = cls.residuals_batch(mats, scorer.src, scorer.dst)
            costs = _cost(res_all, thr2, scorer.scoring)
            j = int(np.argmin(costs))
            cand = cls.from_trusted(mats[j])
            if costs[j] < best_cost:
                best_model, best_res, best_cost = cand, res_all[j], float(costs[j])
            iterate(cand, res_all[j])
    return best_model, best_res, best_cost


def _polish(model, res, cost, scorer: _Scorer, fit, num_iter: int):
    """Refit on the inliers with `fit` until the inlier set stops changing."""
    m = scorer.model_class.min_samples
    for _ in range(num_iter):
        inl = res * res <= scorer.thr2
        if inl.sum() < m:
            break
        cand = fit(inl, model)
        if not cand:
            break
        r = scorer.residuals(cand)
        c = scorer.cost(r)
        new_inl = r * r <= scorer.thr2
        if c > cost:
            break
        model, res, cost = cand, r, c
        if np.array_equal(new_inl, inl):
            break
    return model, res, cost


def _check_ransac_input(src, dst, model_class, threshold, confidence, max_iter):
    s = check_points(src, "src")
    if getattr(model_class, "min_samples", None) is None:
        raise TypeError(f"model_class must be a model class with min_samples; got {model_class!r}")
    d = check_points(dst, "dst", dim=s.shape[1])
    if len(s) != len(d):
        raise ValueError(f"dst must have as many points as src ({len(s)}); got {len(d)}")
    m = int(model_class.min_samples)
    if len(s) < m:
        raise ValueError(
            f"{model_class.__name__} needs at least {m} correspondences (src, dst); got {len(s)}"
        )
    threshold = check_positive(threshold, "threshold")
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must be in (0, 1); got {confidence!r}")
    if int(max_iter) < 1:
        raise ValueError(f"max_iter must be >= 1; got {max_iter!r}")
    return s, d, m, threshold


def ransac(
    src: object,
    dst: object,
    model_class: type,
    *,
    threshold: float,
    confidence: float = 0.99,
    max_iter: int = 2000,
    scoring: str = "msac",
    local_optimization: bool = False,
    lo_num_inner: int = 10,
    lo_num_steps: int = 4,
    lo_multiplier: float = 3.0,
    refine: bool = True,
    min_inliers: int | None = None,
    batch_size: int = 32,
    rng: int | np.random.Generator | None = None,
) -> RansacResult:
    """Robustly fit `model_class` to correspondences with RANSAC [1]_.

    Parameters
    ----------
    src, dst : array_like of shape (N, 2)
        Corresponding points.
    model_class : type
        A model class, e.g. `HomographyModel` or `FundamentalModel`.
    threshold : float
        Inlier threshold on the residual (pixels).
    confidence : float, default 0.99
        Probability p of having drawn at least one all-inlier sample; the number
        of iterations adapts to the inlier ratio w of the best model,
        ``k = log(1 - p) / log(1 - w^m)``.
    max_iter : int, default 2000
        Upper bound on the number of hypotheses.
    scoring : {"msac", "ransac"}, default "msac"
        "msac" minimises the truncated quadratic ``sum min(r^2, threshold^2)``
        [2]_; "ransac" maximises the inlier count.
    local_optimization : bool, default False
        Run LO-RANSAC's local optimisation [3]_ whenever a new best model is
        found (see `lo_ransac`).
    lo_num_inner : int, default 10
        Inner RANSAC iterations of the local optimisation.
    lo_num_steps : int, default 4
        Steps of the iterated least squares with shrinking threshold.
    lo_multiplier : float, default 3.0
        Initial threshold of the iterated least squares, in units of `threshold`.
    refine : bool, default True
        Refit the best model on its inliers by minimising the transfer error
        (the model's ``refine``) until the inlier set stops changing.
    min_inliers : int, optional
        Fewest inliers accepted; ``min(N, 2 * min_samples)`` by default, so a
        minimal sample alone (which always fits itself) does not count as a model.
    batch_size : int, default 32
        Hypotheses fitted and scored together (vectorised).
    rng : int or numpy.random.Generator, optional
        Seed or generator; fixed seeds give identical results.

    Returns
    -------
    RansacResult
        Falsy with a message when no model reaches `min_inliers` (e.g. all outliers).

    Raises
    ------
    ValueError
        Invalid shapes, non-finite values, too few points, bad parameters.
    """
    s, d, m, threshold = _check_ransac_input(src, dst, model_class, threshold, confidence, max_iter)
    if scoring not in ("msac", "ransac"):
        raise ValueError(f"scoring must be 'msac' or 'ransac'; got {scoring!r}")
    n = len(s)
    min_inl = min(n, 2 * m) if min_inliers is None else int(min_inliers)
    if min_inl < m:
        raise ValueError(f"min_inliers must be >= min_samples ({m}); got {min_inliers}")
    gen = np.random.default_rng(rng)
    scorer = _Scorer(model_class, s, d, threshold, scoring)
    thr2 = scorer.thr2
    max_iter = int(max_iter)
    batch_size = max(1, int(batch_size))

    best_model = None
    best_res = None
    best_cost = math.inf
    needed = float(max_iter)
    it = 0
    while it < min(needed, max_iter):
        count = int(min(batch_size, max_iter - it, max(1, math.ceil(needed - it))))
        idx = _draw_samples(gen, n, m, count)
        it += count
        ss, ds = s[idx], d[idx]
        ok = model_class.sample_ok(ss, ds)
        if not ok.any():
            continue
        mats, valid = model_class.fit_minimal_batch(ss[ok], ds[ok])
        mats = mats[valid]
        if len(mats) == 0:
            continue
        res = model_class.residuals_batch(mats, s, d)
        costs = _cost(res, thr2, scoring)
        k = int(np.argmin(costs))
        if costs[k] >= best_cost:
            continue
        cand = model_class.from_trusted(mats[k])
        cand_res = res[k]
        cand_cost = float(costs[k])
        if local_optimization:
            cand, cand_res, cand_cost = _local_optimization(
                cand,
                cand_res,
                scorer,
                gen,
                num_inner=int(lo_num_inner),
                num_steps=max(1, int(lo_num_steps)),
                multiplier=float(lo_multiplier),
            )
        best_model, best_res, best_cost = cand, cand_res, cand_cost
        w = float(np.count_nonzero(best_res * best_res <= thr2)) / n
        needed = adaptive_num_iterations(w, m, confidence=confidence)

    if best_model is None:
        return RansacResult(
            None,
            np.zeros(n, dtype=bool),
            it,
            math.inf,
            math.inf,
            "no non-degenerate sample found (all samples degenerate)",
        )
    if refine:
        # Least squares on the inliers until they stop changing (the local optimisation
        # has already iterated them), then the model's geometric refinement
        # (Levenberg-Marquardt for homographies).
        if not local_optimization:
            best_model, best_res, best_cost = _polish(
                best_model, best_res, best_cost, scorer, scorer.fit, 3
            )
        best_model, best_res, best_cost = _polish(
            best_model,
            best_res,
            best_cost,
            scorer,
            lambda inl, model: model.refine_trusted(s[inl], d[inl], None),
            1,
        )
    try:
        best_model = model_class(best_model.matrix)
    except ValueError as err:
        return RansacResult(
            None, np.zeros(n, dtype=bool), it, best_cost, math.inf, f"degenerate model: {err}"
        )
    inliers = best_res * best_res <= thr2
    k = int(inliers.sum())
    rmse = float(np.sqrt(np.mean(best_res[inliers] ** 2))) if k else math.inf
    if k < min_inl:
        return RansacResult(
            None,
            np.zeros(n, dtype=bool),
            it,
            best_cost,
            math.inf,
            f"no model with at least {min_inl} inliers (best had {k}): "
            "too many outliers or too small a threshold",
        )
    return RansacResult(best_model, inliers, it, best_cost, rmse)


def lo_ransac(src: object, dst: object, model_class: type, **options: Any) -> RansacResult:
    """LO-RANSAC (Chum, Matas & Kittler [3]_): `ransac` with local optimisation.

    Each time a new best model is found it is first refitted by least squares on
    its inliers I, then improved by an inner RANSAC that draws `lo_num_inner`
    non-minimal samples of ``min(|I| / 2, 7 m)`` points from I (fitted in one call,
    `SubsetFitter.fit_batch`, and scored together); the best of them is followed by
    iterated least squares on the inliers of a threshold shrinking from
    ``lo_multiplier * threshold`` to `threshold` in `lo_num_steps` steps, and the
    model of lowest MSAC cost is kept. The sample size and the early stop
    of the iteration when the inlier set no longer changes are this
    implementation's choices (Lebeda et al. [4]_ study such cost bounds). All
    keyword options of `ransac` apply.

    Examples
    --------
    >>> import numpy as np
    >>> from motion4d.geometry import HomographyModel, lo_ransac
    >>> rng = np.random.default_rng(0)
    >>> src = rng.uniform(0, 100, (50, 2))
    >>> dst = src + [5.0, -3.0]
    >>> dst[:10] = rng.uniform(0, 100, (10, 2))
    >>> res = lo_ransac(src, dst, HomographyModel, threshold=1.0, rng=0)
    >>> bool(res), res.num_inliers
    (True, 40)
    """
    options["local_optimization"] = True
    return ransac(src, dst, model_class, **options)


def sequential_ransac(
    src: object,
    dst: object,
    model_class: type,
    *,
    threshold: float,
    max_models: int = 10,
    min_inliers: int | None = None,
    local_optimization: bool = True,
    rng: int | np.random.Generator | None = None,
    **options: Any,
) -> MultiModelResult:
    """Find several models one after the other (sequential RANSAC, [5]_ section 4.2.2).

    Fit the dominant model with `ransac`, remove its inliers, and repeat on the
    remaining points until `max_models` are found or the best model has fewer
    than `min_inliers` inliers.

    Parameters
    ----------
    src, dst : array_like of shape (N, 2)
    model_class : type
    threshold : float
        Inlier threshold (pixels).
    max_models : int, default 10
    min_inliers : int, optional
        Smallest support of a model; ``max(2 * min_samples, ceil(0.05 N))`` by default.
    local_optimization : bool, default True
        Use LO-RANSAC for every model.
    rng : int or numpy.random.Generator, optional
    **options
        Other keyword options of `ransac`.

    Returns
    -------
    MultiModelResult
    """
    s, d, m, threshold = _check_ransac_input(
        src,
        dst,
        model_class,
        threshold,
        options.get("confidence", 0.99),
        options.get("max_iter", 2000),
    )
    n = len(s)
    if int(max_models) < 1:
        raise ValueError(f"max_models must be >= 1; got {max_models!r}")
    min_inl = max(2 * m, math.ceil(0.05 * n)) if min_inliers is None else int(min_inliers)
    if min_inl < m:
        raise ValueError(f"min_inliers must be >= min_samples ({m}); got {min_inliers}")
    gen = np.random.default_rng(rng)
    labels = np.full(n, -1, dtype=np.int64)
    models: list = []
    sets: list = []
    remaining = np.arange(n)
    message = f"found {max_models} models (max_models)"
    while len(models) < int(max_models):
        if len(remaining) < max(m, min_inl):
            message = f"fewer than {max(m, min_inl)} points left"
            break
        res = ransac(
            s[remaining],
            d[remaining],
            model_class,
            threshold=threshold,
            local_optimization=local_optimization,
            min_inliers=min_inl,
            rng=gen,
            **options,
        )
        if not res:
            message = res.message
            break
        idx = remaining[res.inliers]
        labels[idx] = len(models)
        models.append(res.model)
        sets.append(idx.astype(np.int64))
        remaining = remaining[~res.inliers]
    return MultiModelResult(models, sets, labels, message)
