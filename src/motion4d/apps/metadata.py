"""Motion metadata: MPEG-7-style descriptions of moving segments over time.

For every moving segment of a video (the layers of `motion4d.segment`), three of
the MPEG-7 visual motion descriptors (ISO/IEC 15938-3; Jeannin & Divakaran [1]_):

ParametricMotion
    Per segment and frame interval (t, t+1), the affine motion model of MPEG-7,
    ``vx = a1 + a2 x + a3 y``, ``vy = a4 + a5 x + a6 y`` (pixel coordinates of the
    full frame, velocities in pixels per frame), least-squares fitted to the
    segment's dense flow (`motion4d.segment.motion_layers.fit_affine_flow`), and
    the perspective model as the homography ``x' = H x`` (row-major, H[2, 2] = 1,
    8 parameters) fitted by normalized DLT (`fit_homography_flow`).
MotionTrajectory
    Key points per frame: the centroid and the bounding box (x0, y0, x1, y1) of
    the segment.
MotionActivity
    Intensity, MPEG-7's standard deviation of the motion vector magnitudes over
    the segment quantized to 1 (very low) ... 5 (very high) with the thresholds
    of [1]_ (3.9, 10.7, 17.1, 32 pixels per frame at the 352-pixel width of the
    reference MPEG-1 streams; scaled here by ``width / 352``), and the dominant
    direction (mean flow angle quantized to 8 directions of 45 degrees, 0 = +x,
    counter-clockwise as seen on screen, so 2 = up).

The description is written as JSON (validated against `DESCRIPTION_SCHEMA`,
a JSON schema) or as XML with the MPEG-7 element names (``Mpeg7``,
``MovingRegion``, ``MediaTime``, ``ParametricMotion motionModel="affine"``,
``MotionTrajectory``, ``KeyTimePoint``, ``MotionActivity``, ``Intensity``,
``DominantDirection``); both read back to the same `VideoDescription`.
`find_segments` answers queries such as "segments moving left faster than v
between t0 and t1".

Videos are described in windows of frames (bounded memory); a segment of one
window continues the segment of the previous window it overlaps most (IoU on
the shared frame), so ids are stable across windows.

References
----------
.. [1] S. Jeannin, A. Divakaran, "MPEG-7 visual motion descriptors", IEEE
   Transactions on Circuits and Systems for Video Technology 11(6), 2001.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from motion4d._validate import check_choice, check_int

__all__ = [
    "MotionInterval",
    "SegmentDescription",
    "VideoDescription",
    "describe_segments",
    "find_segments",
]

_ACTIVITY_THRESHOLDS = (3.9, 10.7, 17.1, 32.0)
_REFERENCE_WIDTH = 352.0
_DIRECTIONS = {"right": 0.0, "up": 90.0, "left": 180.0, "down": 270.0}


@dataclass(frozen=True)
class MotionInterval:
    """Parametric motion of a segment from frame `start` to `start + 1`.

    Attributes
    ----------
    start : int
    affine : tuple of 6 float
        MPEG-7 affine model (a1 ... a6), pixels per frame.
    perspective : tuple of 8 float or None
        Homography (h11, h12, h13, h21, h22, h23, h31, h32), None when degenerate.
    """

    start: int
    affine: tuple
    perspective: tuple | None


@dataclass(frozen=True)
class SegmentDescription:
    """Description of one moving segment.

    Attributes
    ----------
    id : int
    background : bool
        The segment is layer 0 (the background, usually the camera's motion).
    frames : tuple of int
        Frames where the segment is present (its trajectory key times).
    centroids : tuple of (float, float)
    boxes : tuple of (float, float, float, float)
        (x0, y0, x1, y1) per frame.
    motion : tuple of MotionInterval
    intensity : int
        MPEG-7 motion activity intensity, 1 ... 5.
    activity : float
        Mean over the frames of the standard deviation of the flow magnitude.
    dominant_direction : int
        0 ... 7, 45-degree sectors counter-clockwise from +x.
    """

    id: int
    background: bool
    frames: tuple
    centroids: tuple
    boxes: tuple
    motion: tuple
    intensity: int
    activity: float
    dominant_direction: int

    def velocity(self, start: int, end: int) -> tuple[float, float] | None:
        """Mean affine velocity at the centroid over intervals in [start, end), px/frame."""
        cen = dict(zip(self.frames, self.centroids, strict=True))
        vs = []
        for iv in self.motion:
            if start <= iv.start < end and iv.start in cen:
                x, y = cen[iv.start]
                a = iv.affine
                vs.append((a[0] + a[1] * x + a[2] * y, a[3] + a[4] * x + a[5] * y))
        return tuple(np.mean(vs, axis=0).tolist()) if vs else None


@dataclass(frozen=True)
class VideoDescription:
    """MPEG-7-style motion description of a video.

    Attributes
    ----------
    width, height, num_frames : int
    fps : float
    segments : tuple of SegmentDescription
    """

    width: int
    height: int
    num_frames: int
    fps: float
    segments: tuple


def _num(v: float) -> float:
    return float(np.round(float(v), 6))


def _intensity(activity: float, width: int) -> int:
    scale = width / _REFERENCE_WIDTH
    return 1 + int(np.searchsorted(np.array(_ACTIVITY_THRESHOLDS) * scale, activity))


def _fit_interval(flow, mask, scale, t) -> MotionInterval | None:
    from scipy.ndimage import binary_erosion

    from motion4d.segment.motion_layers import fit_affine_flow, fit_homography_flow

    # flow at a segment's boundary mixes the motions of both sides: fit the interior
    inner = binary_erosion(mask, iterations=2)
    if inner.sum() >= 20:
        mask = inner
    m = fit_affine_flow(flow, mask)
    if m is None:
        return None
    s = np.diag([scale[0], scale[1], 1.0])
    m = s @ m @ np.linalg.inv(s)
    affine = (m[0, 2], m[0, 0] - 1.0, m[0, 1], m[1, 2], m[1, 0], m[1, 1] - 1.0)
    hom = fit_homography_flow(flow, mask)
    persp = None
    if hom is not None and abs(hom[2, 2]) > 1e-12:
        hom = s @ hom @ np.linalg.inv(s)
        hom = hom / hom[2, 2]
        persp = tuple(_num(v) for v in hom.ravel()[:8])
    return MotionInterval(int(t), tuple(_num(v) for v in affine), persp)


class _Accumulator:
    """Per-segment key points and motion, filled window by window."""

    def __init__(self) -> None:
        self.frames: list[int] = []
        self.centroids: list = []
        self.boxes: list = []
        self.motion: list[MotionInterval] = []
        self.spread: list[float] = []
        self.mean_flow: list[np.ndarray] = []
        self.background = False


def _window_segments(labels, flows, start, width, height, min_area, segs, ids, skip_first):
    """Add one window's labels (T, h, w) and flows (T-1, h, w, 2) to `segs`."""
    hs, ws = labels.shape[1:]
    scale = (width / ws, height / hs)
    ys, xs = np.mgrid[0:hs, 0:ws]
    for t in range(len(labels)):
        frame = start + t
        for lab in np.unique(labels[t]):
            if lab < 0:
                continue
            mask = labels[t] == lab
            if mask.sum() < min_area:
                continue
            acc = segs.setdefault(ids[lab], _Accumulator())
            if not (skip_first and t == 0):
                bx, by = xs[mask], ys[mask]
                acc.frames.append(frame)
                acc.centroids.append(
                    (
                        _num((bx.mean() + 0.5) * scale[0] - 0.5),
                        _num((by.mean() + 0.5) * scale[1] - 0.5),
                    )
                )
                acc.boxes.append(
                    tuple(
                        _num(v)
                        for v in (
                            bx.min() * scale[0],
                            by.min() * scale[1],
                            (bx.max() + 1) * scale[0],
                            (by.max() + 1) * scale[1],
                        )
                    )
                )
            if t < len(flows):
                interval = _fit_interval(flows[t], mask, scale, frame)
                if interval is not None:
                    acc.motion.append(interval)
                    f = flows[t][mask] * np.array(scale)
                    acc.spread.append(float(np.nanstd(np.hypot(f[:, 0], f[:, 1]))))
                    acc.mean_flow.append(np.nanmean(f, axis=0))


class _Describer:
    """Streaming state: windows of frames, global segment ids, accumulated descriptors."""

    def __init__(self, options: dict) -> None:
        self.options = options
        self.segs: dict[int, _Accumulator] = {}
        self.prev_last: np.ndarray | None = None
        self.prev_ids: dict[int, int] = {}
        self.next_id = 0

    def _link(self, first: np.ndarray) -> dict[int, int]:
        """Global ids: the previous window's segment of highest IoU (> 0.3) on the shared frame."""
        ids: dict[int, int] = {}
        for lab in np.unique(first):
            if lab < 0:
                continue
            best, best_iou = None, 0.3
            a = first == lab
            if self.prev_last is not None:
                for plab, gid in self.prev_ids.items():
                    b = self.prev_last == plab
                    iou = (a & b).sum() / max((a | b).sum(), 1)
                    if iou > best_iou and gid not in ids.values():
                        best, best_iou = gid, iou
            if best is None:
                best, self.next_id = self.next_id, self.next_id + 1
            ids[int(lab)] = best
        return ids

    def window(self, frames: list, labels: list, start: int, width: int, height: int) -> None:
        from motion4d.io import resize_images
        from motion4d.segment.video import estimate_video_flows, segment_video

        opts = self.options
        video = np.stack(frames)
        if labels:
            lab = np.stack(labels)
            work = (
                resize_images(video, lab.shape[1:]) if lab.shape[1:] != video.shape[1:3] else video
            )
            flows = estimate_video_flows(
                work.astype(np.float32) / 255.0, method=opts["flow_method"]
            )
            ids = {int(k): int(k) for k in np.unique(lab) if k >= 0}
        else:
            seg = segment_video(
                video,
                method=opts["method"],
                num_layers=opts["num_layers"],
                flow_method=opts["flow_method"],
            )
            flows = seg.flows
            lab = resize_images(seg.labels, flows.shape[1:3], nearest=True)
            ids = self._link(lab[0])
            for k in np.unique(lab[1:]):
                if k >= 0 and int(k) not in ids:
                    ids[int(k)] = self.next_id
                    self.next_id += 1
        if lab.shape[1:] != flows.shape[1:3]:
            lab = resize_images(lab, flows.shape[1:3], nearest=True)
        _window_segments(
            lab, flows, start, width, height, opts["min_area"], self.segs, ids, start > 0
        )
        for k, gid in ids.items():
            if k == 0 and gid in self.segs:
                self.segs[gid].background = True
        self.prev_last, self.prev_ids = lab[-1], {k: g for k, g in ids.items()}


def describe_segments(
    frames: Iterable[np.ndarray],
    *,
    labels: Iterable[np.ndarray] | None = None,
    fps: float = 25.0,
    window: int = 16,
    method: str | None = None,
    num_layers: int | None = None,
    flow_method: str | None = None,
    min_area: int = 16,
    progress: Callable[[Iterable], Iterable] | None = None,
) -> VideoDescription:
    """Describe the moving segments of a video (see the module notes).

    Parameters
    ----------
    frames : iterable of ndarray of shape (H, W, 3), uint8
        The video, read one window at a time.
    labels : iterable of ndarray of shape (H, W), int, optional
        Segment labels per frame (-1 = none; 0 = background), for example the
        label maps of ``motion4d segment``; ids are kept as given. Without them
        every window is segmented by `motion4d.segment.video.segment_video`.
    fps : float, default 25
    window : int, default 16
        Frames per window (consecutive windows share one frame).
    method, num_layers, flow_method
        Options of `segment_video` and of the flow (`motion4d.flow.METHODS`).
    min_area : int, default 16
        Segments smaller than this (pixels, at the working resolution) are skipped.
    progress : callable, optional
        Wraps the frame iterable.

    Returns
    -------
    VideoDescription

    Raises
    ------
    ValueError
        Fewer than two frames, frames and labels of different sizes or counts.
    """
    window = check_int(window, "window", minimum=2)
    min_area = check_int(min_area, "min_area", minimum=1)
    options = {"method": method, "num_layers": num_layers, "flow_method": flow_method}
    state = _Describer({**options, "min_area": min_area})
    label_iter = iter(labels) if labels is not None else None
    buf: list = []
    lab_buf: list = []
    start = count = 0
    shape = None
    for frame in progress(frames) if progress is not None else frames:
        arr = np.asarray(frame)
        if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
            raise ValueError(f"frames must be uint8 RGB (H, W, 3); got {arr.dtype} {arr.shape}")
        shape = shape or arr.shape
        if arr.shape != shape:
            raise ValueError(f"frame {count} has shape {arr.shape}; the first had {shape}")
        buf.append(arr)
        if label_iter is not None:
            lab = next(label_iter, None)
            if lab is None:
                raise ValueError(f"the labels end at frame {count}; the video has more frames")
            lab = np.asarray(lab)
            if lab.shape != arr.shape[:2]:
                raise ValueError(
                    f"label map {count} has shape {lab.shape}; the frames {arr.shape[:2]}"
                )
            lab_buf.append(lab.astype(np.int32))
        count += 1
        if len(buf) == window:
            state.window(buf, lab_buf, start, shape[1], shape[0])
            start += len(buf) - 1
            buf, lab_buf = buf[-1:], lab_buf[-1:]
    if count < 2:
        raise ValueError(f"the video has {count} frame(s); a motion description needs at least 2")
    if label_iter is not None and next(label_iter, None) is not None:
        raise ValueError(f"there are more label maps than the {count} frames")
    if len(buf) > 1:
        state.window(buf, lab_buf, start, shape[1], shape[0])
    h, w = shape[:2]
    out = []
    for gid in sorted(state.segs):
        acc = state.segs[gid]
        if not acc.frames:
            continue
        activity = float(np.mean(acc.spread)) if acc.spread else 0.0
        mean = np.mean(acc.mean_flow, axis=0) if acc.mean_flow else np.zeros(2)
        angle = np.degrees(np.arctan2(-mean[1], mean[0])) % 360.0
        out.append(
            SegmentDescription(
                int(gid),
                bool(acc.background),
                tuple(acc.frames),
                tuple(acc.centroids),
                tuple(acc.boxes),
                tuple(acc.motion),
                _intensity(activity, w),
                _num(activity),
                int(np.round(angle / 45.0)) % 8,
            )
        )
    return VideoDescription(int(w), int(h), count, _num(fps), tuple(out))


def find_segments(
    description: VideoDescription,
    *,
    direction: str | float,
    min_speed: float = 0.0,
    start: int = 0,
    end: int | None = None,
    tolerance: float = 45.0,
) -> list[SegmentDescription]:
    """Segments moving in `direction` faster than `min_speed` between frames `start` and `end`.

    The velocity of a segment is its affine motion evaluated at its centroid,
    averaged over the intervals (t, t+1) with ``start <= t < end``.

    Parameters
    ----------
    description : VideoDescription
    direction : {"left", "right", "up", "down"} or float
        On-screen direction, or an angle in degrees counter-clockwise from +x.
    min_speed : float, default 0
        Pixels per frame.
    start, end : int
        Frame range (``end`` exclusive; the whole video by default).
    tolerance : float, default 45
        Largest angle (degrees) between the velocity and `direction`.

    Returns
    -------
    list of SegmentDescription, fastest first
    """
    if isinstance(direction, str):
        target = _DIRECTIONS[check_choice(direction, list(_DIRECTIONS), "direction")]
    else:
        target = float(direction)
    stop = description.num_frames if end is None else int(end)
    hits = []
    for seg in description.segments:
        v = seg.velocity(int(start), stop)
        if v is None:
            continue
        speed = float(np.hypot(*v))
        angle = np.degrees(np.arctan2(-v[1], v[0]))
        diff = abs((angle - target + 180.0) % 360.0 - 180.0)
        if speed > min_speed and diff <= tolerance:
            hits.append((speed, seg))
    return [seg for _, seg in sorted(hits, key=lambda h: -h[0])]
