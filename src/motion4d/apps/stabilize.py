"""Video stabilization from motion4d's own tracks, streamed with a bounded look-ahead.

The camera path comes from KLT tracks (`motion4d.track.KLTTracker`): for every pair of
consecutive frames the motion ``F_t`` (frame t to frame t-1) is fitted to the tracked
points by LO-RANSAC (`motion4d.geometry.lo_ransac`) with a similarity, affine or
homography model, so points on independently moving objects are rejected as outliers.
The path is smoothed by a Gaussian filter (the default) or by the L1-optimal camera path
of Grundmann, Kwatra and Essa [1]_ (`motion4d.apps.camera_path`), and each frame is warped
by its update transform ``B_t``. Borders are either warped in full and filled by
mosaicing (the full-frame idea of Matsushita et al. [2]_ without their motion
inpainting): from the nearest of the next held input frames that sees the pixel, warped
into the output by the known path, then from the previous stabilized frame (a running
mosaic, already aligned in the stabilized coordinates), the default; or cropped (the
centred crop window of `crop_ratio` is scaled back to the full frame; the L1 path keeps
it free of black by construction, the Gaussian path is shrunk towards the input where
it would not be).

Memory is constant in the video length: the L1 path is solved in overlapping windows
of `window` frames whose first three updates are fixed to the previous window's
solution (the sliding-window scheme of [1]_, section 4) and frames are emitted
`window - lookahead` at a time; the Gaussian path needs ``ceil(3 sigma)`` frames of
look-ahead. Only those frames are held.

References
----------
.. [1] M. Grundmann, V. Kwatra, I. Essa, "Auto-directed video stabilization with robust
   L1 optimal camera paths", CVPR 2011.
.. [2] Y. Matsushita, E. Ofek, W. Ge, X. Tang, H.-Y. Shum, "Full-frame video
   stabilization with motion inpainting", IEEE TPAMI 28(7), 2006.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from motion4d._registry import Registry
from motion4d._validate import check_choice, check_int, check_positive
from motion4d.apps.camera_path import (
    crop_window,
    gaussian_path_updates,
    l1_optimal_updates,
    limit_to_crop,
)

__all__ = [
    "BORDER_MODES",
    "MOTION_MODELS",
    "SMOOTHING",
    "CameraMotionEstimator",
    "StabilizeParams",
    "StabilizedFrame",
    "Stabilizer",
    "stabilize_frames",
    "stabilize_video",
    "warp_frame",
]

MOTION_MODELS = Registry("stabilization motion model")
MOTION_MODELS.register("affine", "affine", summary="6 dof affine inter-frame motion (the default)")
MOTION_MODELS.register("similarity", "similarity", summary="4 dof: translation, rotation, zoom")
MOTION_MODELS.register(
    "homography", "homography", summary="8 dof; the L1 path uses its affine part"
)

SMOOTHING = Registry("smoothing method")
SMOOTHING.register(
    "gaussian", "gaussian", summary="Gaussian low-pass of the camera path (the default)"
)
SMOOTHING.register(
    "l1",
    "l1",
    summary="L1-optimal camera path (Grundmann, Kwatra & Essa 2011), LP with HiGHS",
)

BORDER_MODES = ("fill", "crop")
_FILL_FRAMES = 8  # held input frames searched for a fill-mode border, nearest first


@dataclass(frozen=True)
class StabilizeParams:
    """Options of the stabilizer.

    Parameters
    ----------
    model : {"affine", "similarity", "homography"}, default "affine"
        Inter-frame motion model fitted by LO-RANSAC. Handheld footage moves by more
        than a similarity between frames (rolling-shutter skew, perspective); the shear
        a similarity leaves in the path stays in the output as wobble (issue 15: the
        output's path acceleration on realshort 0.69 px/frame^2 with a similarity, 0.25
        with an affine model, Gaussian path).
    smoothing : {"gaussian", "l1"}, default "gaussian"
        Path smoother. The Gaussian low-pass keeps the intended camera motion (pans,
        tilts) and removes the shake: the output path's spectrum is the input's times
        the filter's response, which decreases with frequency, so the share of low
        frequencies can only grow. The L1-optimal path prefers a static camera and
        spends its crop margin on cancelling slow intended motion; on short clips the
        near-static path it leaves is then dominated by the residual wobble of the
        motion estimates (on the real 36-frame clip realshort its stability score fell
        below the input's, issue 15).
    crop_ratio : float, default 0.8
        Side of the centred crop window over the frame side. With ``border="crop"`` the
        window is the output (0.9 keeps 81 % of the area); with ``"fill"`` it is the part
        of every output frame guaranteed to come from the current input frame (the L1
        path's inclusion constraint), the rest being filled.
    border : {"fill", "crop"}, default "fill"
        Warp the whole frame and fill what falls outside the input from the next held
        input frames (nearest first), then from the previous stabilized frame (a
        running mosaic); or scale the crop window up to the frame.
    sigma : float, default 15
        Gaussian smoothing, frames (look-ahead ``ceil(3 sigma)``).
    window : int, default 60
        Frames per L1 window.
    lookahead : int, optional
        Frames at the end of an L1 window that are re-solved by the next window
        (``window // 2`` by default).
    threshold : float, default 2.0
        LO-RANSAC inlier threshold, pixels.
    max_features : int, default 400
        KLT features tracked at once.
    max_zoom : float, default 1.0
        Extra zoom the L1 path may add beyond the crop window (its scale entries are
        bounded below by ``1 / max_zoom``; the paper's bound 0.9 is ``max_zoom=1.11``).
    seed : int, default 0
        RANSAC seed.
    """

    model: str = "affine"
    smoothing: str = "gaussian"
    crop_ratio: float = 0.8
    border: str = "fill"
    sigma: float = 15.0
    window: int = 60
    lookahead: int | None = None
    threshold: float = 2.0
    max_features: int = 400
    max_zoom: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        MOTION_MODELS.get(self.model)
        SMOOTHING.get(self.smoothing)
        check_choice(self.border, BORDER_MODES, "border mode")
        ratio = check_positive(self.crop_ratio, "crop_ratio")
        if ratio > 1.0:
            raise ValueError(f"crop_ratio must be in (0, 1]; got {self.crop_ratio}")
        check_positive(self.sigma, "sigma")
        check_positive(self.threshold, "threshold")
        check_int(self.window, "window", minimum=8)
        if self.lookahead is not None:
            check_int(self.lookahead, "lookahead", minimum=1, maximum=self.window - 4)
        check_int(self.max_features, "max_features", minimum=8)
        if not 1.0 <= check_positive(self.max_zoom, "max_zoom") <= 1.5:
            raise ValueError(f"max_zoom must be in [1, 1.5]; got {self.max_zoom}")


class StabilizedFrame(NamedTuple):
    """One output frame: its index, the image and the warp that made it.

    Attributes
    ----------
    index : int
    image : ndarray of shape (H, W, 3), uint8
    warp : ndarray of shape (3, 3)
        Maps output pixel coordinates to input frame pixel coordinates.
    """

    index: int
    image: np.ndarray
    warp: np.ndarray


class CameraMotionEstimator:
    """Streaming inter-frame camera motion from KLT tracks and LO-RANSAC.

    Parameters
    ----------
    model : {"similarity", "affine", "homography"}
    threshold : float
        Inlier threshold, pixels.
    max_features : int
        KLT features tracked at once (replenished every frame).
    seed : int
        RANSAC seed.

    Attributes
    ----------
    num_failed : int
        Frame pairs where no model was found (the identity is used).
    """

    def __init__(
        self,
        model: str = "similarity",
        *,
        threshold: float = 2.0,
        max_features: int = 400,
        seed: int = 0,
    ) -> None:
        from motion4d.apps._common import camera_motion_tracker
        from motion4d.geometry import get_model

        self._model = get_model(MOTION_MODELS.get(model).function)
        self._threshold = float(threshold)
        self._tracker = camera_motion_tracker(max_features)
        self._rng = np.random.default_rng(seed)
        self._prev: tuple[np.ndarray, np.ndarray] | None = None
        self.num_failed = 0

    def update(self, frame: np.ndarray) -> np.ndarray:
        """Track into `frame` and return ``F_t`` (3 x 3, frame t to frame t-1; I at t=0)."""
        from motion4d.geometry import lo_ransac

        ids, pts = self._tracker.update(frame)
        prev, self._prev = self._prev, (ids, pts)
        if prev is None:
            return np.eye(3)
        _, a, b = np.intersect1d(prev[0], ids, assume_unique=True, return_indices=True)
        if len(a) >= 2 * self._model.min_samples:
            res = lo_ransac(
                pts[b], prev[1][a], self._model, threshold=self._threshold, rng=self._rng
            )
            if res:
                m = np.array(res.model.matrix, dtype=np.float64)
                return m / m[2, 2]
        self.num_failed += 1
        return np.eye(3)


def _warp_valid(frame: np.ndarray, warp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`frame` resampled at ``warp @ [x, y, 1]`` and the mask of pixels inside it."""
    import cv2

    h, w = frame.shape[:2]
    m = np.asarray(warp, dtype=np.float64)
    if np.abs(m[2, :2]).max() < 1e-12:
        a = m[:2] / m[2, 2]

        def do(img, interp):
            return cv2.warpAffine(img, a, (w, h), flags=interp | cv2.WARP_INVERSE_MAP)
    else:

        def do(img, interp):
            return cv2.warpPerspective(img, m, (w, h), flags=interp | cv2.WARP_INVERSE_MAP)

    out = do(frame, cv2.INTER_LINEAR)
    return out, do(np.full((h, w), 255, np.uint8), cv2.INTER_NEAREST) > 0


def _sample_at(
    image: np.ndarray, warp: np.ndarray, xs: np.ndarray, ys: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Which output pixels (xs, ys) `image` sees through `warp`, and its samples there.

    Returns the mask of pixels whose source ``warp @ [x, y, 1]`` falls inside `image`
    (the nearest pixel exists, as for `_warp_valid`) and their bilinear samples, (K, 3).
    Only the K pixels inside are resampled, so the cost is that of the hole, not of
    the frame.
    """
    import cv2

    m = np.asarray(warp, dtype=np.float64)
    z = m[2, 0] * xs + m[2, 1] * ys + m[2, 2]
    u = (m[0, 0] * xs + m[0, 1] * ys + m[0, 2]) / z
    v = (m[1, 0] * xs + m[1, 1] * ys + m[1, 2]) / z
    h, w = image.shape[:2]
    inside = (u >= -0.5) & (u < w - 0.5) & (v >= -0.5) & (v < h - 0.5)
    k = int(inside.sum())
    if k == 0:
        return inside, np.empty((0, 3), np.uint8)
    # remap takes 2-D maps with sides below 2^15: the K points as rows of 1024
    cols = 1024
    rows = -(-k // cols)
    maps = np.zeros((2, rows * cols), np.float32)
    maps[0, :k], maps[1, :k] = u[inside], v[inside]
    out = cv2.remap(
        image,
        maps[0].reshape(rows, cols),
        maps[1].reshape(rows, cols),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    return inside, out.reshape(rows * cols, -1)[:k]


def warp_frame(
    frame: np.ndarray,
    warp: np.ndarray,
    *,
    fill_from: np.ndarray | None = None,
    neighbours: Iterable[tuple[np.ndarray, np.ndarray]] = (),
) -> np.ndarray:
    """Resample `frame` at ``warp @ [x, y, 1]`` for every output pixel (x, y).

    Parameters
    ----------
    frame : ndarray of shape (H, W, 3), uint8
    warp : ndarray of shape (3, 3)
        Output pixel coordinates to input pixel coordinates.
    fill_from : ndarray of shape (H, W, 3), optional
        Pixels that fall outside the input (and outside every neighbour) are taken
        from this image (else black).
    neighbours : iterable of (frame, warp)
        Other input frames with the warp from the same output coordinates into each;
        pixels outside `frame` are taken from the first neighbour that sees them,
        before `fill_from` (mosaicing from neighbouring frames, Matsushita et al.).

    Returns
    -------
    ndarray of shape (H, W, 3), uint8
    """
    out, valid = _warp_valid(frame, warp)
    if fill_from is None and not neighbours:
        return out
    ys, xs = np.nonzero(~valid)
    for other, w in neighbours:
        if not len(xs):
            break
        seen, values = _sample_at(other, w, xs.astype(np.float64), ys.astype(np.float64))
        out[ys[seen], xs[seen]] = values
        ys, xs = ys[~seen], xs[~seen]
    if fill_from is not None:
        out[ys, xs] = fill_from[ys, xs]
    return out


class Stabilizer:
    """Streaming stabilizer: `push` frames (optionally with known motion), then `flush`.

    Parameters
    ----------
    params : StabilizeParams, optional
    **options
        `StabilizeParams` fields overriding `params`.

    Notes
    -----
    At most ``window`` (L1) or ``ceil(3 sigma) + 1`` (Gaussian) frames are held;
    the camera path is kept only over the same span, re-anchored as it slides.

    Examples
    --------
    >>> from motion4d.synth import make_shaky_video
    >>> video = make_shaky_video(height=64, width=80, num_frames=12)
    >>> stab = Stabilizer(smoothing="gaussian", sigma=2.0)
    >>> out = [f for frame in video for f in stab.push(frame)] + stab.flush()
    >>> len(out), out[0].image.shape
    (12, (64, 80, 3))
    """

    def __init__(self, params: StabilizeParams | None = None, **options: object) -> None:
        base = params if params is not None else StabilizeParams()
        self.params = StabilizeParams(**{**base.__dict__, **options}) if options else base
        self._estimator: CameraMotionEstimator | None = None
        self._shape: tuple[int, int] | None = None
        self._count = 0
        self._pending: deque[tuple[int, np.ndarray]] = deque()
        self._motions: list[np.ndarray] = []  # L1: motions of the current window
        self._win_start = 0
        self._fixed: np.ndarray | None = None
        self._path: deque[np.ndarray] = deque()  # Gaussian: path over the kept span
        self._path_start = 0
        self._last: np.ndarray | None = None
        p = self.params
        self._radius = int(np.ceil(3.0 * p.sigma))
        self.max_buffered = 0

    @property
    def num_failed(self) -> int:
        """Frame pairs whose motion could not be estimated (identity used)."""
        return 0 if self._estimator is None else self._estimator.num_failed

    def push(self, frame: np.ndarray, motion: np.ndarray | None = None) -> list[StabilizedFrame]:
        """Add the next frame; returns the frames that are ready (possibly none).

        Parameters
        ----------
        frame : ndarray of shape (H, W, 3), uint8
        motion : ndarray of shape (3, 3), optional
            Known ``F_t`` (frame t to frame t-1); estimated from tracks when omitted.
        """
        img = np.asarray(frame)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"frame must be (H, W, 3) uint8; got {img.shape} {img.dtype}")
        if self._shape is None:
            self._shape = img.shape[:2]
        elif img.shape[:2] != self._shape:
            raise ValueError(f"frame size changed from {self._shape} to {img.shape[:2]}")
        if motion is None:
            if self._estimator is None:
                p = self.params
                self._estimator = CameraMotionEstimator(
                    p.model, threshold=p.threshold, max_features=p.max_features, seed=p.seed
                )
            motion = self._estimator.update(img)
        f = np.asarray(motion, dtype=np.float64)
        if f.shape != (3, 3) or not np.isfinite(f).all():
            raise ValueError(f"motion must be a finite (3, 3) matrix; got shape {f.shape}")
        if self._count == 0:
            f = np.eye(3)
        self._pending.append((self._count, img))
        self._count += 1
        self.max_buffered = max(self.max_buffered, len(self._pending))
        if self.params.smoothing == "l1":
            self._motions.append(self._l1_motion(f))
            if len(self._motions) >= self.params.window:
                return self._solve_l1(final=False)
            return []
        return self._gaussian_step(f, final=False)

    def flush(self) -> list[StabilizedFrame]:
        """Emit every frame still held (call once after the last `push`)."""
        if not self._pending:
            return []
        if self.params.smoothing == "l1":
            return self._solve_l1(final=True)
        return self._gaussian_step(None, final=True)

    # -- L1 ------------------------------------------------------------------
    def _l1_motion(self, f: np.ndarray) -> np.ndarray:
        g = f / f[2, 2]
        g[2] = (0.0, 0.0, 1.0)
        return g

    def _solve_l1(self, *, final: bool) -> list[StabilizedFrame]:
        p = self.params
        h, w = self._shape
        path_model = "similarity" if p.model == "similarity" else "affine"
        updates = l1_optimal_updates(
            np.array(self._motions),
            w,
            h,
            crop_ratio=p.crop_ratio,
            model=path_model,
            fixed=self._fixed,
            scale_bounds=(1.0 / p.max_zoom, 1.1),
        )
        s = self._win_start
        lookahead = p.lookahead if p.lookahead is not None else p.window // 2
        end = s + len(updates) if final else s + len(updates) - lookahead
        out = []
        motions = self._motions
        while self._pending and self._pending[0][0] < end:
            idx, img = self._pending.popleft()

            def to_frame(j, idx=idx):  # frame idx to frame j > idx: (F_{idx+1} .. F_j)^-1
                acc = np.eye(3)
                for f in motions[idx - s + 1 : j - s + 1]:
                    acc = np.linalg.solve(f, acc)
                return acc

            out.append(self._render(idx, img, updates[idx - s], to_frame))
        if not final:
            new_start = end - 3
            self._fixed = updates[new_start - s : end - s]
            self._motions = self._motions[new_start - s :]
            self._win_start = new_start
        return out

    # -- Gaussian ------------------------------------------------------------
    def _gaussian_step(self, f: np.ndarray | None, *, final: bool) -> list[StabilizedFrame]:
        if f is not None:
            last = self._path[-1] if self._path else np.eye(3)
            c = last @ f
            self._path.append(c / c[2, 2])
        r = self._radius
        out = []
        newest = self._path_start + len(self._path) - 1
        while self._pending and (final or self._pending[0][0] + r <= newest):
            idx, img = self._pending.popleft()
            path = np.array(self._path)
            ps = self._path_start
            b = gaussian_path_updates(path, sigma=self.params.sigma, centre=idx - ps)

            def to_frame(j, idx=idx, path=path, ps=ps):  # frame idx to frame j: C_j^-1 C_idx
                return np.linalg.solve(path[j - ps], path[idx - ps])

            out.append(self._render(idx, img, b, to_frame))
            # keep the path from idx + 1 - r on, re-anchored at its first frame
            while self._path_start < idx + 1 - r:
                self._path.popleft()
                self._path_start += 1
            if self._path:
                anchor = np.linalg.inv(self._path[0])
                self._path = deque(anchor @ m for m in self._path)
        return out

    # -- output --------------------------------------------------------------
    def _render(
        self,
        index: int,
        image: np.ndarray,
        update: np.ndarray,
        to_frame: Callable[[int], np.ndarray] | None = None,
    ) -> StabilizedFrame:
        """Warp one frame; in fill mode the border comes from the next held frames.

        `to_frame(j)` maps frame `index` to a later held frame j. Border pixels are
        taken from the nearest of the next `_FILL_FRAMES` held input frames that sees
        them, then from the previous stabilized frame.
        """
        p = self.params
        h, w = self._shape
        if p.border == "crop":
            corners = crop_window(w, h, p.crop_ratio)
            if p.smoothing == "gaussian":
                update = limit_to_crop(update, corners, w, h)
            x0, y0 = corners[0]
            scale = np.array([[p.crop_ratio, 0, x0], [0, p.crop_ratio, y0], [0, 0, 1.0]])
            warp = update @ scale
            result = warp_frame(image, warp)
        else:
            warp = np.asarray(update, dtype=np.float64)
            fill = self._last if self._last is not None else image
            ahead = [] if to_frame is None else list(self._pending)[:_FILL_FRAMES]
            neighbours = ((img, to_frame(j) @ warp) for j, img in ahead)
            result = warp_frame(image, warp, fill_from=fill, neighbours=neighbours)
            self._last = result
        return StabilizedFrame(index, result, warp)


def stabilize_frames(
    frames: Iterable[np.ndarray],
    params: StabilizeParams | None = None,
    *,
    motions: Iterable[np.ndarray] | None = None,
    **options: object,
) -> Iterator[StabilizedFrame]:
    """Stabilize a stream of frames, yielding `StabilizedFrame` in order.

    Parameters
    ----------
    frames : iterable of ndarray of shape (H, W, 3), uint8
    params : StabilizeParams, optional
    motions : iterable of ndarray of shape (3, 3), optional
        Known inter-frame motions ``F_t`` (frame t to t-1), one per frame.
    **options
        `StabilizeParams` fields.

    Yields
    ------
    StabilizedFrame

    Raises
    ------
    ValueError
        If there are fewer than two frames or frames change size.
    """
    stab = Stabilizer(params, **options)
    motion_iter = iter(motions) if motions is not None else None
    count = 0
    for frame in frames:
        motion = next(motion_iter) if motion_iter is not None else None
        count += 1
        yield from stab.push(frame, motion)
    if count < 2:
        raise ValueError(f"video must have at least 2 frames to stabilize; got {count}")
    yield from stab.flush()


def stabilize_video(
    source: str | os.PathLike[str],
    output: str | os.PathLike[str],
    params: StabilizeParams | None = None,
    *,
    progress: Callable[[Iterable[np.ndarray]], Iterable[np.ndarray]] | None = None,
    **options: object,
) -> int:
    """Stabilize the video `source` into the mp4 `output` (written atomically).

    Parameters
    ----------
    source : path-like
        Video file, image folder or glob (see `motion4d.io.VideoReader`).
    output : path-like
        Output ``.mp4``.
    params : StabilizeParams, optional
    progress : callable, optional
        Wraps the frame iterator (for a progress bar).
    **options
        `StabilizeParams` fields.

    Returns
    -------
    int
        Number of frames written.
    """
    from motion4d.apps._common import write_video
    from motion4d.io import VideoReader

    reader = VideoReader(source)
    frames: Iterable[np.ndarray] = reader if progress is None else progress(reader)
    return write_video(stabilize_frames(frames, params, **options), output, reader.fps)
