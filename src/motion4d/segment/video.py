"""Dense motion segmentation of a whole video: the result, `VIDEO_METHODS` and `segment_video`.

Every method turns the frames (and the flow between consecutive frames) into a
label map per frame; `segment_video` then gives the layers consistent
identities over time (`motion4d.segment.temporal.relabel_video`, unless the method's ids
already name one layer over the whole video: ``meta["video_ids"]``) and names
them (`motion4d.segment.layer_naming`): the layer with the most pixels on the frame
border over the video is the background, label 0, and the other layers are numbered
1, 2, ... by decreasing area. -1 marks unlabelled pixels. Two support checks follow
(`motion4d.segment.layer_support`): a region of a moving layer that the background's
motion explains photometrically returns to the background (flow leaking into a plain
wall, noise blobs of a static camera), and a layer present in fewer than three frames
is absorbed by the layers around it, so a label names one object through the clip.
When `num_layers` is given and more layers come out (layers appearing in later
frames get new identities), `select_objects` keeps the background and the
``num_layers - 1`` most object-like layers and merges the others into the background.

The methods (`VIDEO_METHODS`, the default first; the default pipeline lives in
`motion4d.segment.video_graphcut`, the baseline in `motion4d.segment.naive_baseline`, the
others in `motion4d.segment.video_adapters`):

``graphcut``
    The flow of each frame clustered by k-means into more layers than asked
    (``background_layers - 1`` extra), identities kept along the flow; layers
    that one motion describes merged (Wang & Adelson [1]_); the most
    object-like layers named the objects and the rest, the camera-induced
    layers of a scene with parallax or reflections, grouped as the background
    (`select_objects`). A Potts MRF over the groups then refines the labels
    with GrabCut's iterations [4]_: motion likelihood of each group (its best
    layer: a homography per background layer, an affine motion per object),
    a colour GMM per group over the video, the labels propagated from the
    previous frame, contrast-sensitive smoothness, solved by alpha-expansion
    [2]_ (one exact max-flow with two groups).
``graphcut-layers``
    Wang-Adelson affine layers (`motion_layers`) per frame, seeded with the
    previous frame's motions, refined by a contrast-sensitive Potts MRF solved
    with alpha-expansion (`graphcut.refine_labels`) whose data term adds a
    colour model of each layer and the labels propagated along the flow.
    Options: ``init="kmeans"`` starts from k-means of the flow instead of the
    layers; ``scale=2.5`` truncates the flow cost at a robust multiple of the
    median residual instead of the fixed ``threshold`` (pixels).
``layers`` / ``layers-homography``
    Wang-Adelson layers alone [1]_ (affine or homography motions).
``dominant``
    Sequential RANSAC homographies from tracked corners, dense photometric
    assignment (for large motions).
``ncut``
    Normalized cuts on spatio-temporal graphs of `window` frames.
``kmeans`` / ``kmeans-xy`` / ``meanshift``
    Clustering of (u, v) or (u, v, x, y) (the naive baselines).
``naive``
    The floor of the issue: OpenCV DIS flow, a RANSAC homography fitted to it as
    the camera motion, the residual thresholded, the largest connected
    component kept as the one object (always two layers).

References
----------
.. [1] J. Y. A. Wang, E. H. Adelson, "Representing moving images with layers",
   IEEE Transactions on Image Processing 3(5), 1994.
.. [2] Y. Boykov, O. Veksler, R. Zabih, "Fast approximate energy minimization
   via graph cuts", IEEE TPAMI 23(11), 2001.
.. [3] J. Shi, J. Malik, "Motion segmentation and tracking using normalized
   cuts", ICCV 1998.
.. [4] C. Rother, V. Kolmogorov, A. Blake, "GrabCut: interactive foreground
   extraction using iterated graph cuts", SIGGRAPH 2004.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from motion4d._registry import Registry
from motion4d._validate import check_flow, check_image, check_int
from motion4d.flow.video_flows import backward_flow_from_forward, estimate_video_flows
from motion4d.io.image import fit_size, resize_images
from motion4d.segment import temporal
from motion4d.segment.layer_naming import name_layers, select_objects
from motion4d.segment.layer_support import prune_layers, static_regions
from motion4d.segment.naive_baseline import naive_labels
from motion4d.segment.video_adapters import (
    dominant_labels,
    graphcut_layers_labels,
    kmeans_labels,
    kmeans_xy_labels,
    layers_homography_labels,
    layers_labels,
    meanshift_labels,
    ncut_labels,
)
from motion4d.segment.video_graphcut import graphcut_labels

__all__ = ["VIDEO_METHODS", "VideoSegmentation", "segment_video"]


@dataclass(frozen=True)
class VideoSegmentation:
    """Result of `segment_video`; falsy (with `message`) when nothing was segmented.

    Attributes
    ----------
    labels : ndarray of shape (T, H, W), int32
        At the frames' size, or at the working size when asked (`segment_video`).
        0 = background, 1..K-1 = objects, -1 = unlabelled.
    flows : ndarray of shape (T-1, H, W, 2), float32
        Flow from each frame to the next, at the working resolution.
    method : str
    seconds : float
        Wall time of the segmentation (flow included).
    message : str
    """

    labels: np.ndarray
    flows: np.ndarray
    method: str
    seconds: float
    message: str = ""

    def __bool__(self) -> bool:
        return bool((self.labels >= 0).any())

    @property
    def num_layers(self) -> int:
        """Number of distinct layers in the labels."""
        return len(np.unique(self.labels[self.labels >= 0]))


VIDEO_METHODS: Registry[Callable[..., np.ndarray]] = Registry("video segmentation method")
"""Registered dense video segmentation methods in listing order; the first is the default.

Each function is called as ``function(frames, flows, motion, *, num_layers, rng, **options)
-> labels`` with frames (T, H, W, 3) float16 in [0, 1], flows (T-1, H, W, 2) float16 (a view
of motion), motion (T, H, W, 2) float16 (forward flow, and for the last frame the negated
backward flow), and labels (T, H, W) int with arbitrary ids. They are stored at half precision
for the whole video (`WORK_DTYPE`): a method converts one frame at a time.
``meta["needs_flow"]`` says whether `segment_video` must estimate dense flow for it;
``meta["video_ids"]`` (default False) that its ids already name the same layer in every
frame (no per-frame relabelling then).
"""

VIDEO_METHODS.register(
    "graphcut",
    graphcut_labels,
    summary=(
        "k-means layers merged and grouped (objects, multi-layer background), GrabCut-style MRF"
    ),
    needs_flow=True,
    video_ids=True,
)
VIDEO_METHODS.register(
    "graphcut-layers",
    graphcut_layers_labels,
    summary=(
        "affine layers refined by a contrast-sensitive Potts MRF (alpha-expansion), temporal prior"
    ),
    needs_flow=True,
)
VIDEO_METHODS.register(
    "layers", layers_labels, summary="Wang-Adelson affine motion layers (1994)", needs_flow=True
)
VIDEO_METHODS.register(
    "layers-homography",
    layers_homography_labels,
    summary="Wang-Adelson layers, homographies",
    needs_flow=True,
)
VIDEO_METHODS.register(
    "dominant",
    dominant_labels,
    summary="sequential RANSAC homographies on tracked corners, photometric dense assignment",
    needs_flow=False,
)
VIDEO_METHODS.register(
    "ncut",
    ncut_labels,
    summary="normalized cuts on a spatio-temporal graph (Shi & Malik)",
    needs_flow=True,
)
VIDEO_METHODS.register(
    "kmeans", kmeans_labels, summary="k-means of the flow (u, v) (naive baseline)", needs_flow=True
)
VIDEO_METHODS.register(
    "kmeans-xy",
    kmeans_xy_labels,
    summary="k-means of (u, v, x, y) (naive baseline)",
    needs_flow=True,
)
VIDEO_METHODS.register(
    "meanshift",
    meanshift_labels,
    summary="mean-shift of the flow (u, v) (naive baseline)",
    needs_flow=True,
)
VIDEO_METHODS.register(
    "naive",
    naive_labels,
    summary=(
        "DIS flow, RANSAC homography camera motion, residual threshold, largest component (floor)"
    ),
    needs_flow=False,
)


WORK_DTYPE = np.float16
"""Storage of the working frames and motion of `segment_video`, the arrays it holds for the
whole video: float16 keeps 11 significant bits (frames: errors below 2.5e-4, a sixteenth of
an 8-bit grey level; flow: below 0.016 px up to 32 px of motion) at half the memory of
float32. Every consumer converts a frame at a time to float32 (`check_image`,
`check_flow`)."""


def _check_frames(
    frames: Iterable[np.ndarray] | np.ndarray, max_side: int | None
) -> tuple[np.ndarray, tuple[int, int]]:
    """Validate the frames and shrink each to the working size as it arrives.

    Returns the (T, hs, ws, 3) working frames, float16 in [0, 1] (`WORK_DTYPE`), and the
    input size (h, w): only one full-size frame is held at a time, so a long or large video
    costs its working size, 6 bytes per pixel and frame.
    """
    out = []
    size = None
    for t, frame in enumerate(frames):
        img = check_image(frame, f"frames[{t}]", min_size=8)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        if size is None:
            size = img.shape[:2]
            work = fit_size(size[0], size[1], max_side)
        elif img.shape[:2] != size:
            raise ValueError(
                f"frames change size: frames[0] is {size[1]}x{size[0]}, "
                f"frames[{t}] is {img.shape[1]}x{img.shape[0]}"
            )
        out.append(resize_images(img[None], work)[0].astype(WORK_DTYPE))
    if len(out) < 2:
        raise ValueError(f"frames must hold at least 2 frames; got {len(out)}")
    video = np.empty((len(out), *out[0].shape), WORK_DTYPE)
    for t in range(len(out)):  # np.stack would hold every frame twice at its peak
        video[t], out[t] = out[t], None
    return video, size


def segment_video(
    frames: Iterable[np.ndarray] | np.ndarray,
    *,
    method: str | None = None,
    num_layers: int | None = None,
    flow_method: str | None = None,
    flows: np.ndarray | None = None,
    max_side: int | None = 640,
    flow_max_side: int | None = 320,
    rng: int | np.random.Generator | None = 0,
    progress: Callable[[Iterable], Iterable] | None = None,
    full_resolution: bool = True,
    static_test: bool = True,
    min_frames: int = 3,
    **options: object,
) -> VideoSegmentation:
    """Assign every pixel of a video to a moving layer.

    Parameters
    ----------
    frames : sequence of ndarray of shape (H, W, 3) or (H, W), or ndarray (T, H, W[, 3])
        At least two frames of one size (uint8 or float in [0, 1]).
    method : str, optional
        A key of `VIDEO_METHODS`; the first (``"graphcut"``) by default.
    num_layers : int, optional
        Number of layers K including the background (labels 0..K-1). By default
        the layer methods find it; the clustering methods then use 2. Extra
        layers are merged into the background (`select_objects`).
    flow_method : str, optional
        A key of `motion4d.flow.METHODS` for the dense flow (the registry's
        default when None).
    flows : ndarray of shape (T-1, H, W, 2), optional
        Precomputed flow between consecutive frames (then no flow is estimated).
    max_side : int or None, default 640
        Frames larger than this on their longer side are processed downsampled
        to it; labels come back at full resolution.
    flow_max_side : int or None, default 320
        The flow is estimated at most this size (`estimate_video_flows`).
    rng : int or numpy.random.Generator, optional
    progress : callable, optional
        Wraps the iterable of frame pairs whose flow is estimated (a progress bar).
    full_resolution : bool, default True
        Return the labels at the frames' size; False returns them at the working size
        (`max_side`), for callers that stream the output and upsample one frame at a time
        (the CLI does: a long 4K video then never holds full-size label maps).
    static_test : bool, default True
        Return to the background every region of a moving layer that the background's
        motion explains photometrically (`motion4d.segment.layer_support.static_regions`:
        flow that leaked into a textureless wall, noise blobs of a static camera).
    min_frames : int, default 3
        A layer present in fewer frames is absorbed by the layers around it
        (`motion4d.segment.layer_support.prune_layers`).
    **options
        Keyword options of the chosen method.

    Returns
    -------
    VideoSegmentation

    Raises
    ------
    ValueError
        Fewer than two frames, frames of changing size, unknown method, `flows`
        of the wrong shape, or `num_layers` below 1 or above what the frame holds.

    Notes
    -----
    The methods see the whole video, so memory grows with its length at the working
    size (`max_side`), never with the frames' size: the frames (float16, 6 bytes per
    pixel), the motion (float16, 4), and in the default method the group and layer maps
    that the graph-cut passes relabel in place (int16, 2 bytes each) and the colour codes
    (2), about 16 bytes per working pixel and frame: 3.7 MB a frame at 640x360, 1.1 GB for
    300 frames. ``tests/segment/test_video_memory.py`` holds it below 40 bytes.
    """
    start = time.perf_counter()
    spec = VIDEO_METHODS.get(method)
    name = spec.name
    work, (h, w) = _check_frames(frames, max_side)
    nt, hs, ws = work.shape[:3]
    if num_layers is not None:
        # at most one layer per 12 x 12 pixels of the working frame
        num_layers = check_int(num_layers, "num_layers", minimum=1, maximum=max(1, hs * ws // 144))
    # one array holds the motion at half precision, and the flows are a view of it
    motion = np.empty((nt, hs, ws, 2), WORK_DTYPE)
    if flows is not None:
        given = np.asarray(flows)
        if given.shape != (nt - 1, h, w, 2):
            raise ValueError(f"flows must have shape {(nt - 1, h, w, 2)}; got {given.shape}")
        scale = np.array([ws / w, hs / h], np.float32)
        for t, f in enumerate(given):  # a frame at a time: no float32 copy of the video
            last = resize_images(np.nan_to_num(check_flow(f, "flows"))[None], (hs, ws))[0]
            motion[t] = last = last * scale
    elif spec.meta["needs_flow"]:
        fl = estimate_video_flows(
            work, method=flow_method, max_side=flow_max_side, progress=progress
        )
        motion[:-1], last = fl, fl[-1]
        del fl
    else:
        last = np.zeros((hs, ws, 2), np.float32)
        motion[:-1] = last
    motion[-1] = backward_flow_from_forward(last)
    fl = motion[:-1]
    gen = np.random.default_rng(rng)
    raw = spec.function(work, fl, motion, num_layers=num_layers, rng=gen, **options)
    raw = np.asarray(raw, np.int32)
    if not spec.meta.get("video_ids", False):
        raw = temporal.relabel_video(raw, fl)
    if num_layers is not None:
        raw = select_objects(raw, motion, num_layers)
    labels = name_layers(raw)
    del raw  # video-long arrays are released as soon as they are used up
    if static_test and (flows is not None or spec.meta["needs_flow"]):
        # the test needs the background's motion: a method without dense flow has none
        labels[static_regions(work, labels, motion, rng=gen)] = 0
    del work
    labels = prune_layers(labels, min_frames=min_frames)
    labels = name_layers(labels)
    if full_resolution:
        labels = resize_images(labels, (h, w), nearest=True)
    labels = labels.astype(np.int32)
    seconds = time.perf_counter() - start
    message = "" if (labels >= 0).any() else "no pixel could be assigned to a layer"
    return VideoSegmentation(labels, fl.astype(np.float32, copy=False), name, seconds, message)
