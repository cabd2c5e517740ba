"""Robust variational optical flow after Sun, Roth and Black (Classic+NL).

The public functions are thin: they validate the frames and call `_classic_flow`, the
pure solver, which runs graduated non-convexity stages of coarse-to-fine warping around an
IRLS / SOR solver of the linearised robust energy (numba kernels in `_variational_numba`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion4d._validate import check_image_pair, check_int
from motion4d.flow.median import median_flow, occlusion_weights, weighted_median_flow
from motion4d.flow.pyramid import build_pyramid, pyramid_sizes
from motion4d.flow.structure_texture import decompose_scaled, rescale_range
from motion4d.flow.warp import resize_flow

__all__ = ["FAST_PARAMS", "VariationalFlowParams", "flow_fast", "flow_variational"]

_DERIVATIVE = np.array([[1.0, -8.0, 0.0, 8.0, -1.0]], np.float32) / np.float32(12.0)


@dataclass(frozen=True)
class VariationalFlowParams:
    """Options of `flow_variational` (defaults: Classic+NL-fast of Sun et al. [1]_, [2]_).

    The defaults are the published settings of the authors' "Classic+NL-fast" variant:
    Classic+NL with 3 warps per level and 2 GNC stages instead of 10 and 3 (the full
    Classic+NL is ``VariationalFlowParams(num_warps=10, gnc_stages=3)``).

    Attributes
    ----------
    smoothness : float, default 3.0
        Weight lambda of the spatial term against the data term (images on [0, 255]).
    penalty_exponent : float, default 0.45
        Exponent a of the generalised Charbonnier ``rho(x) = (x^2 + eps^2)^a`` used for the
        data and the spatial terms (0.5 is the Charbonnier / TV-L1 penalty).
    penalty_epsilon : float, default 1e-3
        eps of the generalised Charbonnier.
    gnc_stages : int, default 2
        Graduated non-convexity stages: the penalty is ``alpha x^2 + (1 - alpha) rho(x)``,
        alpha going linearly from 1 (quadratic) to 0 (robust). 1 means robust only (which
        cannot leave a constant initial flow, whose IRLS smoothness weights are huge).
    pyramid_scale : float, default 0.5
        Down-sampling factor between levels in the first GNC stage.
    pyramid_min_size : int, default 16
        The coarsest level's shorter side is at least this many pixels.
    gnc_pyramid_levels : int, default 2
        Levels used in the later GNC stages, which refine the previous stage's flow.
    gnc_pyramid_scale : float, default 0.8
        Down-sampling factor between those levels (1 / 1.25).
    num_warps : int, default 3
        Warping (re-linearisation) steps per pyramid level.
    num_linear : int, default 1
        IRLS re-weightings per warping step.
    num_sor : int, default 10
        Red-black SOR sweeps per IRLS step (warm-started from the previous warp's flow;
        more sweeps did not change the result on synthetic data).
    sor_omega : float, default 1.9
        Over-relaxation factor of SOR, in (0, 2).
    max_update : float, default 1.0
        Bound on each flow increment component per warping step (pixels); 0 disables.
    median_size : int, default 5
        Median filter applied to the flow after every warping step (3 or 5; 0 disables).
    nonlocal_median : bool, default True
        In the last GNC stage, use the weighted non-local median of Classic+NL near motion
        boundaries (earlier stages use the plain median).
    nonlocal_radius : int, default 7
        Half-size of the non-local window (15 x 15).
    sigma_spatial, sigma_intensity : float, default 7.0
        Weight scales of the non-local median (pixels; intensity on [0, 255]).
    texture : bool, default True
        Estimate the flow on the texture part of a ROF structure-texture decomposition.
    texture_alpha : float, default 0.95
        Fraction of the structure removed.
    rof_theta : float, default 0.125
        ROF fidelity parameter.
    rof_num_iter : int, default 100
        ROF dual iterations.
    derivative_blend : float, default 0.5
        Spatial derivatives are ``b * dI1(x + w) + (1 - b) * dI0(x)``.
    interpolation : {"cubic", "linear"}, default "cubic"
        Interpolation of the warped second frame.
    finest_level : int, default 0
        Stop this many levels (of ratio `pyramid_scale`) above full resolution and
        upsample the result (a speed option).
    matching : bool, default True
        Add the descriptor-matching term of Brox and Malik [3]_ (LDOF) to the energy in
        the first GNC stage: the large-displacement prior (see `descriptor_matches`).
    matching_weight : float, default 3000.0
        Weight beta of the matching term at the coarsest level (the data term's weights
        are on the [0, 255] intensity scale, squared gradients of hundreds).
    matching_decay : float, default 0.0
        The weight at level k of K (0 finest) is ``beta (k / K)^matching_decay`` (0: the
        same at every level but the finest, where the data term alone decides).
    matching_epsilon : float, default 0.5
        epsilon of the matching term's Charbonnier penalty, pixels.
    matching_sigma : float, default 3.0
        Spread of one match over its neighbourhood, full-resolution pixels.
    matching_gate : float, default 0.7
        At the start of each level the term is kept only where the match's 5 x 5 warping
        error is below this fraction of the current flow's (0 keeps it everywhere) ...
    matching_disagreement : float, default 1.0
        ... and where the match differs from the current flow by more than this many
        pixels of the level (where coarse-to-fine warping already follows the motion,
        the matches have nothing to add but their noise).

    References
    ----------
    .. [1] D. Sun, S. Roth and M. J. Black, "Secrets of optical flow estimation and their
       principles", CVPR 2010.
    .. [2] D. Sun, S. Roth and M. J. Black, "A quantitative analysis of current practices in
       optical flow estimation and the principles behind them", IJCV 106(2):115-137, 2014.
    .. [3] T. Brox and J. Malik, "Large displacement optical flow: descriptor matching in
       variational motion estimation", IEEE TPAMI 33(3):500-513, 2011.
    """

    smoothness: float = 3.0
    penalty_exponent: float = 0.45
    penalty_epsilon: float = 1e-3
    gnc_stages: int = 2
    pyramid_scale: float = 0.5
    pyramid_min_size: int = 16
    gnc_pyramid_levels: int = 2
    gnc_pyramid_scale: float = 0.8
    num_warps: int = 3
    num_linear: int = 1
    num_sor: int = 10
    sor_omega: float = 1.9
    max_update: float = 1.0
    median_size: int = 5
    nonlocal_median: bool = True
    nonlocal_radius: int = 7
    sigma_spatial: float = 7.0
    sigma_intensity: float = 7.0
    texture: bool = True
    texture_alpha: float = 0.95
    rof_theta: float = 0.125
    rof_num_iter: int = 100
    derivative_blend: float = 0.5
    interpolation: str = "cubic"
    finest_level: int = 0
    matching: bool = True
    matching_weight: float = 3000.0
    matching_decay: float = 0.0
    matching_epsilon: float = 0.5
    matching_sigma: float = 3.0
    matching_gate: float = 0.7
    matching_disagreement: float = 1.0

    def __post_init__(self) -> None:
        positive = ("smoothness", "penalty_epsilon", "rof_theta", "sigma_spatial")
        positive += ("sigma_intensity", "matching_weight", "matching_epsilon", "matching_sigma")
        for name in positive:
            val = getattr(self, name)
            if not (isinstance(val, int | float) and np.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be a finite number > 0; got {val!r}")
        counts = {
            "gnc_stages": 1,
            "pyramid_min_size": 2,
            "gnc_pyramid_levels": 1,
            "num_warps": 1,
            "num_linear": 1,
            "num_sor": 1,
            "nonlocal_radius": 1,
            "rof_num_iter": 0,
            "finest_level": 0,
        }
        for name, low in counts.items():
            object.__setattr__(self, name, check_int(getattr(self, name), name, minimum=low))
        if not 0.0 < self.penalty_exponent <= 1.0:
            raise ValueError(f"penalty_exponent must be in (0, 1]; got {self.penalty_exponent!r}")
        for name in ("pyramid_scale", "gnc_pyramid_scale"):
            val = getattr(self, name)
            if not 0.0 < val < 1.0:
                raise ValueError(f"{name} must be in (0, 1); got {val!r}")
        if not 0.0 < self.sor_omega < 2.0:
            raise ValueError(f"sor_omega must be in (0, 2); got {self.sor_omega!r}")
        for name in ("matching_decay", "matching_gate", "matching_disagreement"):
            val = getattr(self, name)
            if not (isinstance(val, int | float) and np.isfinite(val) and val >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0; got {val!r}")
        if not self.max_update >= 0.0:
            raise ValueError(f"max_update must be >= 0; got {self.max_update!r}")
        if self.median_size not in (0, 3, 5):
            raise ValueError(f"median_size must be 0, 3 or 5; got {self.median_size!r}")
        for name in ("texture_alpha", "derivative_blend"):
            val = getattr(self, name)
            if not 0.0 <= val <= 1.0:
                raise ValueError(f"{name} must be in [0, 1]; got {val!r}")
        if self.interpolation not in ("cubic", "linear"):
            raise ValueError(
                f"interpolation must be 'cubic' or 'linear'; got {self.interpolation!r}"
            )


FAST_PARAMS = VariationalFlowParams(
    gnc_stages=2,
    num_warps=2,
    num_sor=10,
    nonlocal_median=False,
    rof_num_iter=20,
    interpolation="linear",
    finest_level=1,
    matching=False,
)
"""Options of `flow_fast`: a quadratic then a robust stage, half-resolution finest level,
no matching term (descriptor matching would cost more than the rest of `flow_fast`)."""


def flow_variational(
    image0: np.ndarray, image1: np.ndarray, *, params: VariationalFlowParams | None = None
) -> np.ndarray:
    """Dense optical flow by robust variational estimation (Classic+NL, Sun et al. [1]_, [2]_).

    Minimises, coarse to fine with warping, the energy

    ``E(w) = sum_p rho(I1(p + w_p) - I0(p)) + lambda sum_{p~q} rho(u_p - u_q) + rho(v_p - v_q)``

    with the generalised Charbonnier penalty ``rho(x) = (x^2 + eps^2)^a`` on the texture
    part of the frames, by graduated non-convexity (quadratic, then blends towards the
    robust penalty), iteratively re-weighted least squares with SOR on the linearised
    energy, and a (weighted non-local) median filter of the flow after every warping step.
    For large displacements the first stage's coarse levels add Brox and Malik's matching
    term [3]_ ``beta sum_p c_p psi(|w_p - w1_p|^2)`` towards descriptor matches ``w1``
    (`descriptor_matches`), with ``c`` the matches' spread weight where a match explains
    the frames better than the current flow.

    Parameters
    ----------
    image0, image1 : ndarray of shape (H, W) or (H, W, 3)
        Frames t and t + 1 (uint8, or float in [0, 1]); colour is converted to gray.
    params : VariationalFlowParams, optional
        Options; defaults to `VariationalFlowParams()` (the Classic+NL-fast settings).

    Returns
    -------
    ndarray of shape (H, W, 2), float32
        Flow (u, v) from `image0` to `image1`.

    Raises
    ------
    ValueError
        If the frames differ in size, hold NaN or infinite values, or are smaller than 2 x 2.
    TypeError
        If a frame is not numeric or `params` is not a `VariationalFlowParams`.

    See Also
    --------
    flow_fast : the same machinery with cheaper settings.

    Notes
    -----
    Symbols of [1]_, [2]_ and the parameter names of `VariationalFlowParams`:

    - lambda (weight of the spatial term) is `smoothness` (3 for Classic+NL);
    - the generalised Charbonnier ``(x^2 + epsilon^2)^a`` has ``a = penalty_exponent``
      (0.45) and ``epsilon = penalty_epsilon`` (0.001), for data and spatial terms alike;
    - the GNC stages ("quadratic -> robust") are `gnc_stages` (3 in Classic+NL, 2 in its
      fast variant, the default); the first uses the full pyramid with ratio 0.5
      (`pyramid_scale`) down to about 16 pixels (`pyramid_min_size`), later ones two levels
      (`gnc_pyramid_levels`) with ratio 0.8 (`gnc_pyramid_scale`, i.e. 1 / 1.25);
    - warping steps per level (`num_warps`: 10 in Classic+NL, 3 in the fast variant, the
      default), one linearisation each (`num_linear`), the flow increment limited to
      1 pixel per step (`max_update`);
    - the 5-point derivative filter ``[1, -8, 0, 8, -1] / 12`` with derivatives averaged
      between the warped second and the first frame (blend b = 0.5, `derivative_blend`);
      bicubic warping (`interpolation`);
    - the structure-texture decomposition with ROF theta = 1/8 and 100 iterations, texture
      ``I - 0.95 structure`` (`rof_theta`, `rof_num_iter`, `texture_alpha`);
    - the 5 x 5 median after every warp (`median_size`) and, for the non-local term of
      Classic+NL, its weighted median over a 15 x 15 window (`nonlocal_radius` = 7) with
      sigma_1 = 7 pixels and sigma_2 = 7 grey levels (`sigma_spatial`, `sigma_intensity`)
      and occlusion weights from flow divergence (sigma_d = 0.3) and warping residual
      (sigma_e = 20), applied near motion boundaries (dilated Sobel edges of the flow),
      the plain median elsewhere. The median is applied to the flow itself after each
      warp (the limit of a large coupling weight lambda_2 between the flow and the
      auxiliary flow of the non-local term).

    The matching term follows LDOF [3]_: sparse descriptor matches, a Charbonnier penalty
    ``psi(s^2) = sqrt(s^2 + eps^2)`` (`matching_epsilon`), the weight beta
    (`matching_weight`) and, as there, the term sits inside the coarse-to-fine energy (not
    an initialisation). Departures: it is active at the levels of the first GNC stage above
    the finest (`matching_decay` sets a decrease towards the fine levels; the default keeps
    it constant), each match spreads over a Gaussian of 3 px (`matching_sigma`), the warping
    increment is not bounded where it acts, and it is kept at a pixel only where the
    match's 5 x 5 warping error is below 0.7 times the current flow's (`matching_gate`)
    and the match differs from the flow by more than one pixel of the level
    (`matching_disagreement`): without that gate the matches' pixel-level noise cost
    accuracy on small motions.

    Departures from the authors' code, for speed: the linear systems are solved by
    `num_sor` red-black SOR sweeps (warm-started at the current flow) instead of a direct
    sparse solver; the weighted median runs in the last GNC stage only, with the intensity
    weights tabulated at 1/4 grey level and the median found by bisection to 2^-16 of the
    window's range; gray input only (the colour guide of the weighted median is the gray
    frame); flow is upsampled bilinearly between levels. The GNC blend uses ``x^2`` (on
    the [0, 255] intensity scale) with the same lambda as its quadratic end.

    References
    ----------
    .. [1] D. Sun, S. Roth and M. J. Black, "Secrets of optical flow estimation and their
       principles", CVPR 2010.
    .. [2] D. Sun, S. Roth and M. J. Black, "A quantitative analysis of current practices in
       optical flow estimation and the principles behind them", IJCV 106(2):115-137, 2014.
    .. [3] T. Brox and J. Malik, "Large displacement optical flow: descriptor matching in
       variational motion estimation", IEEE TPAMI 33(3):500-513, 2011.

    Examples
    --------
    >>> from motion4d.synth import make_layered_sequence
    >>> seq = make_layered_sequence(height=48, width=64, num_frames=2)
    >>> flow = flow_variational(seq.frames[0], seq.frames[1])
    >>> flow.shape, flow.dtype
    ((48, 64, 2), dtype('float32'))
    """
    if params is None:
        params = VariationalFlowParams()
    elif not isinstance(params, VariationalFlowParams):
        raise TypeError(f"params must be a VariationalFlowParams; got {type(params).__name__}")
    i0, i1 = check_image_pair(image0, image1, gray=True, min_size=2)
    return _classic_flow(i0, i1, params)


def flow_fast(
    image0: np.ndarray, image1: np.ndarray, *, params: VariationalFlowParams | None = None
) -> np.ndarray:
    """Fast dense optical flow: the robust variational solver with cheap settings.

    Two GNC stages (a quadratic coarse-to-fine pass, then a robust pass on two levels of
    ratio 0.8) that stop at half resolution, two warps per level, 10 SOR sweeps, bilinear
    warping, a short (20 iterations) structure-texture decomposition and the plain 5 x 5
    median, without the descriptor-matching term; the half-resolution flow is upsampled
    to full size.

    Parameters
    ----------
    image0, image1 : ndarray of shape (H, W) or (H, W, 3)
        Frames t and t + 1 (uint8, or float in [0, 1]); colour is converted to gray.
    params : VariationalFlowParams, optional
        Options; defaults to `FAST_PARAMS`.

    Returns
    -------
    ndarray of shape (H, W, 2), float32
        Flow (u, v) from `image0` to `image1`.

    Raises
    ------
    ValueError, TypeError
        As `flow_variational`.

    Notes
    -----
    The energy is that of `flow_variational` (Sun et al. [1]_, Charbonnier-type penalties,
    lambda = 3); only the optimisation budget differs. Stopping one pyramid level above
    full resolution is the speed trick of DIS flow [2]_ (its "finest scale").

    References
    ----------
    .. [1] D. Sun, S. Roth and M. J. Black, "Secrets of optical flow estimation and their
       principles", CVPR 2010.
    .. [2] T. Kroeger, R. Timofte, D. Dai and L. Van Gool, "Fast optical flow using dense
       inverse search", ECCV 2016.
    """
    return flow_variational(image0, image1, params=FAST_PARAMS if params is None else params)


def _prepare(i0: np.ndarray, i1: np.ndarray, p: VariationalFlowParams):
    """Data images on [0, 255] (textures, jointly rescaled) and the guide image."""
    guide = i0 * np.float32(255.0)
    if not p.texture:
        return i0 * np.float32(255.0), i1 * np.float32(255.0), guide
    both = rescale_range(np.stack([i0, i1]), -1.0, 1.0)
    t0, _ = decompose_scaled(both[0], p.rof_theta, p.rof_num_iter, p.texture_alpha)
    t1, _ = decompose_scaled(both[1], p.rof_theta, p.rof_num_iter, p.texture_alpha)
    both = rescale_range(np.stack([t0, t1]), 0.0, 255.0)
    return both[0], both[1], guide


def _derivatives(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import cv2

    ix = cv2.filter2D(image, cv2.CV_32F, _DERIVATIVE, borderType=cv2.BORDER_REFLECT)
    iy = cv2.filter2D(image, cv2.CV_32F, _DERIVATIVE.T, borderType=cv2.BORDER_REFLECT)
    return ix, iy


def _linearise(level0, dx0, dy0, level1, dx1, dy1, flow, blend, interp):
    """Temporal and blended spatial derivatives at the current flow (0 outside the frame)."""
    import cv2

    h, w = level0.shape
    xs = np.arange(w, dtype=np.float32)[None, :] + flow[..., 0]
    ys = np.arange(h, dtype=np.float32)[:, None] + flow[..., 1]
    mode = cv2.INTER_CUBIC if interp == "cubic" else cv2.INTER_LINEAR
    stack = cv2.merge([level1, dx1, dy1])
    warped = cv2.remap(stack, xs, ys, interpolation=mode, borderMode=cv2.BORDER_REPLICATE)
    b = np.float32(blend)
    it = warped[..., 0] - level0
    ix = b * warped[..., 1] + (1 - b) * dx0
    iy = b * warped[..., 2] + (1 - b) * dy0
    outside = (xs < 0) | (xs > w - 1) | (ys < 0) | (ys > h - 1)
    it[outside] = 0.0
    ix[outside] = 0.0
    iy[outside] = 0.0
    return ix, iy, it


def _matching_prior(i0: np.ndarray, i1: np.ndarray, p: VariationalFlowParams):
    """Full-resolution target and weight of the matching term, or None when off or empty."""
    if not p.matching:
        return None
    from motion4d.flow.descriptor_matches import find_matches, match_field

    matches = find_matches(i0, i1, 6, None, 0.85, 4)
    if len(matches.points0) == 0:
        return None
    target, weight = match_field(matches, *i0.shape, sigma=p.matching_sigma)
    return target * weight[..., None], weight


def _level_prior(weighted_target, weight, h, w, beta):
    """The matching term's (mu, mv, beta * weight) at a pyramid level of size (h, w)."""
    import cv2

    height, width = weight.shape
    wl = cv2.resize(weight, (w, h), interpolation=cv2.INTER_AREA)
    tl = cv2.resize(weighted_target, (w, h), interpolation=cv2.INTER_AREA)
    inv = np.where(wl > 1e-6, 1.0 / np.maximum(wl, 1e-6), 0.0).astype(np.float32)
    mu = np.ascontiguousarray(tl[..., 0] * inv * np.float32(w / width))
    mv = np.ascontiguousarray(tl[..., 1] * inv * np.float32(h / height))
    mw = np.ascontiguousarray(wl * np.float32(beta))
    return mu, mv, mw


def _patch_cost(level0, level1, u, v):
    """5 x 5 mean absolute difference of level0 and level1 warped by (u, v)."""
    import cv2

    h, w = level0.shape
    xs = np.arange(w, dtype=np.float32)[None, :] + u
    ys = np.arange(h, dtype=np.float32)[:, None] + v
    warped = cv2.remap(level1, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return cv2.blur(np.abs(warped - level0), (5, 5))


def _gate_prior(level0, level1, flow, mu, mv, mw, ratio, disagreement):
    """Keep the matching term only where the match explains the frames better than the flow.

    A match pulls at a pixel when its displacement's 5 x 5 warping error is below `ratio`
    times that of the current flow and it differs from the flow by more than
    `disagreement` pixels; where coarse-to-fine warping already follows the motion, the
    matches (with their pixel-level noise and outliers) leave it alone.
    """
    keep = np.ones(mw.shape, bool)
    if ratio > 0:
        cost_flow = _patch_cost(level0, level1, flow[..., 0], flow[..., 1])
        cost_match = _patch_cost(level0, level1, mu, mv)
        keep &= cost_match < ratio * cost_flow
    if disagreement > 0:
        keep &= np.hypot(mu - flow[..., 0], mv - flow[..., 1]) > disagreement
    return np.ascontiguousarray(np.where(keep, mw, 0.0), np.float32)


def _classic_flow(i0: np.ndarray, i1: np.ndarray, p: VariationalFlowParams) -> np.ndarray:
    """Pure solver: validated float32 gray frames in [0, 1] -> (H, W, 2) float32 flow."""
    from motion4d.flow._variational_numba import _irls_sor

    d0, d1, guide = _prepare(i0, i1, p)
    height, width = d0.shape
    sizes = pyramid_sizes(height, width, scale=p.pyramid_scale, min_size=p.pyramid_min_size)
    finest = min(p.finest_level, len(sizes) - 1)
    prior = _matching_prior(i0, i1, p)
    no_match = np.zeros((1, 1), np.float32)
    flow = None
    base0 = base1 = base_guide = None
    for stage in range(p.gnc_stages):
        alpha = 0.0 if p.gnc_stages == 1 else 1.0 - stage / (p.gnc_stages - 1)
        nonlocal_stage = p.nonlocal_median and stage == p.gnc_stages - 1
        if stage == 0:
            scale = p.pyramid_scale
            pyr0 = build_pyramid(d0, sizes, scale=scale)
            pyr1 = build_pyramid(d1, sizes, scale=scale)
            guides = build_pyramid(guide, sizes, scale=scale) if nonlocal_stage else None
            levels = range(len(sizes) - 1, finest - 1, -1)
            base0, base1 = pyr0[finest], pyr1[finest]
            if p.nonlocal_median:
                base_guide = build_pyramid(guide, sizes[: finest + 1], scale=scale)[finest]
        else:
            # later stages refine on a short pyramid of ratio gnc_pyramid_scale whose
            # finest level is the first stage's finest level
            scale = p.gnc_pyramid_scale
            sizes = pyramid_sizes(
                *base0.shape, scale=scale, min_size=2, num_levels=p.gnc_pyramid_levels
            )
            pyr0 = build_pyramid(base0, sizes, scale=scale)
            pyr1 = build_pyramid(base1, sizes, scale=scale)
            guides = build_pyramid(base_guide, sizes, scale=scale) if nonlocal_stage else None
            levels = range(len(sizes) - 1, -1, -1)
        for level in levels:
            h, w = sizes[level]
            if flow is None:
                flow = np.zeros((h, w, 2), np.float32)
            flow = np.ascontiguousarray(resize_flow(flow, h, w), np.float32)
            level0, level1 = pyr0[level], pyr1[level]
            dx0, dy0 = _derivatives(level0)
            dx1, dy1 = _derivatives(level1)
            mu = mv = mw = no_match
            if prior is not None and stage == 0 and level > finest:
                beta = p.matching_weight * ((level - finest) / (len(sizes) - 1 - finest)) ** (
                    p.matching_decay
                )
                mu, mv, mw = _level_prior(*prior, h, w, beta)
                mw = _gate_prior(
                    level0, level1, flow, mu, mv, mw, p.matching_gate, p.matching_disagreement
                )
            for _ in range(p.num_warps):
                ix, iy, it = _linearise(
                    level0, dx0, dy0, level1, dx1, dy1, flow, p.derivative_blend, p.interpolation
                )
                u0 = np.ascontiguousarray(flow[..., 0])
                v0 = np.ascontiguousarray(flow[..., 1])
                du = np.zeros((h, w), np.float32)
                dv = np.zeros((h, w), np.float32)
                _irls_sor(
                    ix, iy, it, u0, v0, du, dv, p.smoothness, alpha, p.penalty_epsilon,
                    p.penalty_exponent, p.num_linear, p.num_sor, p.sor_omega, mu, mv, mw,
                    p.matching_epsilon,
                )  # fmt: skip
                if p.max_update > 0:
                    # the increment bound keeps the linearisation valid; where matches
                    # pull, the flow may jump to them
                    free = mw > 0 if mw.shape == du.shape else False
                    du = np.where(free, du, np.clip(du, -p.max_update, p.max_update))
                    dv = np.where(free, dv, np.clip(dv, -p.max_update, p.max_update))
                flow = np.stack([u0 + du, v0 + dv], axis=-1)
                if p.median_size:
                    if nonlocal_stage and min(h, w) > 2 * p.nonlocal_radius:
                        residual = it + ix * du + iy * dv
                        occ = occlusion_weights(flow, residual, 0.3, 20.0)
                        flow = weighted_median_flow(
                            flow, guides[level], occ, p.nonlocal_radius, p.sigma_spatial,
                            p.sigma_intensity, p.median_size,
                        )  # fmt: skip
                    else:
                        flow = median_flow(flow, p.median_size)
    flow = resize_flow(flow, height, width)
    return np.ascontiguousarray(flow, np.float32)
