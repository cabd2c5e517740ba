"""Quality metrics of a stabilized video against its original.

Definitions (the literature's implementations disagree, so they are exact here):

- **Cropping ratio, scale** (Liu et al. [1]_): for every frame t a transform H_t from
  the original frame to the stabilized frame is fitted (SIFT matches, LO-RANSAC; an
  affine model, since only the upper-left block is read and a homography's extra
  degrees of freedom make it unstable on few matches); its scale is
  ``s_t = sqrt(|det A_t|)`` of the upper-left 2 x 2 block A_t, and the ratio is the
  mean over frames of ``min(1, 1 / s_t)``. It ignores black borders.
- **Cropping ratio, area**: the fraction of the original frame's area that survives in
  the largest axis-aligned rectangle of valid (non-border) pixels of the stabilized
  frame, ``mean_t min(1, area(R_t) / area(R'_t)) * min(1, 1 / s_t)^2``, where R_t and
  R'_t are the largest valid rectangles of the stabilized and of the original frame
  (so dark scenery touching the original's edge is not counted against a method).
  Border pixels are the near-black pixels (every channel <= `black_level`) connected to
  the frame edge, so both zooming and black borders lower it.
- **Distortion** [1]_: ``min_t sigma_min(A_t) / sigma_max(A_t)`` (singular values of
  A_t; 1 means no anisotropic scaling or shear), the worst frame.
- **Stability** [1]_: the inter-frame homographies G_t of the stabilized video (KLT
  tracks, LO-RANSAC) are chained into the camera path ``P_t = A_t P_{t-1}``, where A_t
  is the affine part of G_t (its last row set to (0, 0, 1)). Chaining the full
  homographies drifts into perspective on long handheld clips (on 150 frames of
  shaky_walk the chained path's projective terms change the scale by more than 50 %
  across the frame from frame 44 on, after inter-frame terms of a few per cent), and
  then the translation entries of the normalised path mean nothing. Its
  translation signal is ``|(P_t[0, 2], P_t[1, 2])|`` and its rotation signal
  ``atan2(P_t[1, 0], P_t[0, 0])`` (the angle of the linear part; DIFRINT's released code
  read the wrong entry; it also chains ``P_t = P_{t-1} G'_t`` with G'_t mapping frame
  t-1 to t, the reverse order of composition, which agrees with ``P_t = A_t P_{t-1}``
  for pure translations only). For each signal of n samples the energy of the 2nd to 6th
  Fourier components (k = 1 .. 5) is divided by the energy of the components
  k = 1 .. floor((n - 1) / 2), i.e. all but the DC term and, for even n, the Nyquist
  term (exactly the evaluation code most papers share: DFT, DC deleted, first half
  kept). ``stability_translation`` and ``stability_rotation`` are the two ratios and
  ``stability`` is the smaller one (some papers average them instead; both parts are
  reported). The ratio does not depend on the path's amplitude: a near-static output
  (a virtual tripod) is scored by its residual wobble against itself, and a constant
  pan scores below 1 (the DFT's periodic extension of a ramp has a jump), e.g. 0.899
  for a pure ramp of 35 samples.
- **Path acceleration** (a scale-aware complement, not from [1]_): the root mean
  square of the second differences of the same chained path, the translation
  ``(P_t[0, 2], P_t[1, 2])`` in pixels per frame^2 (``acceleration_translation``) and
  the rotation angle in degrees per frame^2 (``acceleration_rotation``); the second
  derivative that the L1-optimal path minimises [2]_. A constant pan scores 0, and
  residual jitter raises it in absolute units whatever else the path does.
- **ITF** (inter-frame transformation fidelity): mean PSNR (8-bit peak) between
  consecutive stabilized frames, gray, over the whole frame.

References
----------
.. [1] S. Liu, L. Yuan, P. Tan, J. Sun, "Bundled camera paths for video stabilization",
   ACM Transactions on Graphics 32(4), 2013 (SIGGRAPH), section 6.
.. [2] M. Grundmann, V. Kwatra, I. Essa, "Auto-directed video stabilization with robust
   L1 optimal camera paths", CVPR 2011.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage

from motion4d._validate import check_int

__all__ = [
    "StabilizationMetrics",
    "border_mask",
    "evaluate_stabilization",
    "largest_valid_rectangle",
    "low_frequency_ratio",
    "path_acceleration",
]


@dataclass(frozen=True)
class StabilizationMetrics:
    """Result of `evaluate_stabilization` (definitions in the module docstring)."""

    cropping_scale: float
    cropping_area: float
    distortion: float
    stability: float
    stability_translation: float
    stability_rotation: float
    acceleration_translation: float
    acceleration_rotation: float
    itf_psnr: float
    num_frames: int

    def as_dict(self) -> dict[str, float]:
        """Plain dict (for JSON)."""
        return asdict(self)


def _numba_rectangle():
    from numba import njit

    @njit(cache=True)
    def kernel(valid):  # pragma: no cover - compiled
        h, w = valid.shape
        heights = np.zeros(w + 1, np.int64)
        stack = np.zeros(w + 2, np.int64)
        best = 0
        for y in range(h):
            for x in range(w):
                heights[x] = heights[x] + 1 if valid[y, x] else 0
            top = 0
            for x in range(w + 1):
                cur = heights[x] if x < w else 0
                while top > 0 and heights[stack[top - 1]] >= cur:
                    hgt = heights[stack[top - 1]]
                    top -= 1
                    left = stack[top - 1] + 1 if top > 0 else 0
                    area = hgt * (x - left)
                    if area > best:
                        best = area
                stack[top] = x
                top += 1
        return best

    return kernel


_RECT_KERNEL = None


def largest_valid_rectangle(valid: np.ndarray) -> int:
    """Area in pixels of the largest axis-aligned rectangle of True pixels.

    The histogram-stack algorithm, row by row (O(H W)).

    Parameters
    ----------
    valid : ndarray of shape (H, W), bool
    """
    global _RECT_KERNEL
    v = np.asarray(valid, dtype=np.bool_)
    if v.ndim != 2:
        raise ValueError(f"valid must be a 2-D mask; got shape {v.shape}")
    if _RECT_KERNEL is None:
        _RECT_KERNEL = _numba_rectangle()
    return int(_RECT_KERNEL(np.ascontiguousarray(v)))


def border_mask(frame: np.ndarray, *, black_level: int = 12) -> np.ndarray:
    """Near-black pixels connected to the frame edge (the border a warp leaves), (H, W) bool."""
    dark = np.asarray(frame).max(axis=-1) <= black_level
    labels, n = ndimage.label(dark)
    if n == 0:
        return dark
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    edge = edge[edge > 0]
    return np.isin(labels, edge)


def low_frequency_ratio(signal: np.ndarray, *, num_low: int = 5) -> float:
    """Energy of Fourier components 1..num_low over components 1..floor((n-1)/2).

    DC and, for an even length n, the Nyquist term are left out (the shared
    evaluation code: DFT, DC deleted, the first half of the rest kept). Returns 1 for a
    signal with no energy outside DC (perfectly constant motion).
    """
    x = np.asarray(signal, dtype=np.float64)
    if len(x) < 3:
        return float("nan")
    spec = np.abs(np.fft.rfft(x)) ** 2
    band = spec[1 : (len(x) - 1) // 2 + 1]
    total = band.sum()
    if total <= 1e-20 * max(1.0, spec[0]):
        return 1.0
    return float(band[:num_low].sum() / total)


def path_acceleration(signal: np.ndarray) -> float:
    """Root mean square of the second differences of a path, (n,) or (n, d).

    For a vector path the norm of each second difference is taken. NaN below 3 samples.
    """
    x = np.asarray(signal, dtype=np.float64)
    if len(x) < 3:
        return float("nan")
    d2 = np.diff(x.reshape(len(x), -1), 2, axis=0)
    return float(np.sqrt(np.mean(np.sum(d2**2, axis=1))))


def _gray(frame: np.ndarray) -> np.ndarray:
    f = np.asarray(frame, dtype=np.float32)
    return f @ np.array([0.299, 0.587, 0.114], np.float32) if f.ndim == 3 else f


def evaluate_stabilization(
    original: str | os.PathLike[str],
    stabilized: str | os.PathLike[str],
    *,
    stride: int = 1,
    black_level: int = 12,
    num_frames: int | None = None,
    seed: int = 0,
) -> StabilizationMetrics:
    """Cropping ratios, distortion, stability and ITF of `stabilized` against `original`.

    Both videos are streamed together (never held in memory).

    Parameters
    ----------
    original, stabilized : path-like
        Videos with the same number of frames (the stabilized one may have any size).
    stride : int, default 1
        Fit the original-to-stabilized homography on every `stride`-th frame only
        (cropping and distortion); stability and ITF always use every frame.
    black_level : int, default 12
        Largest 8-bit value counted as black border.
    num_frames : int, optional
        Only the first `num_frames` frames of both videos (for stabilizers whose output
        is shorter than their input); by default the frame counts must agree.
    seed : int, default 0
        RANSAC seed.

    Returns
    -------
    StabilizationMetrics

    Raises
    ------
    ValueError
        If a video has fewer than 3 frames or the frame counts differ.
    """
    from motion4d.apps.stabilize import CameraMotionEstimator
    from motion4d.io import VideoReader
    from motion4d.track import match_features

    stride = check_int(stride, "stride", minimum=1)
    if num_frames is not None:
        num_frames = check_int(num_frames, "num_frames", minimum=3)
    orig_iter = iter(VideoReader(original))
    est = CameraMotionEstimator("homography", threshold=2.0, max_features=400, seed=seed)
    xy, rot, psnrs, crops, areas, dists = [], [], [], [], [], []
    path = np.eye(3)
    prev_gray = None
    count = 0
    for t, frame in enumerate(VideoReader(stabilized)):
        if num_frames is not None and t >= num_frames:
            break
        orig = next(orig_iter, None)
        if orig is None:
            raise ValueError(f"{str(stabilized)!r} has more frames than {str(original)!r}")
        count += 1
        g = est.update(frame)
        gray = _gray(frame)
        if t:
            # g maps frame t to t-1; chain the affine parts of the frame-(t-1)-to-t motions
            a = g / g[2, 2]
            a[2] = (0.0, 0.0, 1.0)
            path = np.linalg.inv(a) @ path
            xy.append((path[0, 2], path[1, 2]))
            rot.append(np.arctan2(path[1, 0], path[0, 0]))
            mse = float(np.mean((gray - prev_gray) ** 2))
            psnrs.append(10 * np.log10(255.0**2 / max(mse, 1e-10)))
        prev_gray = gray
        if t % stride == 0:
            res = match_features(
                orig, frame, max_features=1000, model="affine", threshold=3.0, rng=seed
            )
            h, w = frame.shape[:2]
            area = largest_valid_rectangle(~border_mask(frame, black_level=black_level))
            ref = largest_valid_rectangle(~border_mask(orig, black_level=black_level))
            area = min(1.0, area / max(ref, 1) * orig.shape[0] * orig.shape[1] / (h * w))
            if res:
                a = np.asarray(res.model.matrix, dtype=np.float64)
                a = a / a[2, 2]
                sv = np.linalg.svd(a[:2, :2], compute_uv=False)
                # the stabilized frame may differ in size: compare like for like
                oh, ow = orig.shape[:2]
                s = np.sqrt(abs(np.linalg.det(a[:2, :2]))) * np.sqrt(oh * ow / (h * w))
                crop = min(1.0, 1.0 / s)
                crops.append(crop)
                dists.append(sv[1] / sv[0])
                areas.append(area * crop**2)
            else:
                crops.append(0.0)
                dists.append(0.0)
                areas.append(0.0)
    if num_frames is None and next(orig_iter, None) is not None:
        raise ValueError(f"{str(original)!r} has more frames than {str(stabilized)!r}")
    if count < 3:
        raise ValueError(f"videos must have at least 3 frames to evaluate; got {count}")
    xy = np.array(xy)
    rot = np.unwrap(np.array(rot))
    s_tr = low_frequency_ratio(np.hypot(xy[:, 0], xy[:, 1]))
    s_rot = low_frequency_ratio(rot)
    return StabilizationMetrics(
        cropping_scale=float(np.mean(crops)),
        cropping_area=float(np.mean(areas)),
        distortion=float(np.min(dists)),
        stability=float(min(s_tr, s_rot)),
        stability_translation=float(s_tr),
        stability_rotation=float(s_rot),
        acceleration_translation=path_acceleration(xy),
        acceleration_rotation=path_acceleration(np.degrees(rot)),
        itf_psnr=float(np.mean(psnrs)),
        num_frames=count,
    )
