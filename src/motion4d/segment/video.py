"""Dense motion segmentation of a whole video: `segment_video` and `VIDEO_METHODS`.

Every method turns the frames (and the flow between consecutive frames) into a
label map per frame; `segment_video` then gives the layers consistent
identities over time (`motion4d.segment.temporal.relabel_video`) and names
them: the layer with the most pixels on the frame border over the video is the
background, label 0, and the other layers are numbered 1, 2, ... by decreasing
area. -1 marks unlabelled pixels. When `num_layers` is given and more layers
come out (layers appearing in later frames get new identities),
`select_objects` keeps the background and the ``num_layers - 1`` most
object-like layers and merges the others into the background.

The methods (`VIDEO_METHODS`, the default first):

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
from scipy import ndimage

from motion4d._registry import Registry
from motion4d._validate import check_flow, check_image, check_int
from motion4d.io.image import fit_size, resize_images
from motion4d.segment import temporal
from motion4d.segment.motion_layers import motion_layers, motion_residuals

__all__ = [
    "VIDEO_METHODS",
    "VideoSegmentation",
    "backward_flow_from_forward",
    "estimate_video_flows",
    "segment_video",
    "select_objects",
]


@dataclass(frozen=True)
class VideoSegmentation:
    """Result of `segment_video`; falsy (with `message`) when nothing was segmented.

    Attributes
    ----------
    labels : ndarray of shape (T, H, W), int32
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


def backward_flow_from_forward(flow: np.ndarray) -> np.ndarray:
    """Approximate flow from frame t+1 back to t by splatting ``-flow`` to ``x + flow``.

    Holes (disocclusions) take the value of the nearest splatted pixel.

    Parameters
    ----------
    flow : ndarray of shape (H, W, 2)

    Returns
    -------
    ndarray of shape (H, W, 2), float32
    """
    f = check_flow(flow)
    h, w = f.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w]
    with np.errstate(invalid="ignore"):
        xd = np.rint(xs + f[..., 0])
        yd = np.rint(ys + f[..., 1])
    ok = np.isfinite(xd) & np.isfinite(yd) & (xd >= 0) & (xd < w) & (yd >= 0) & (yd < h)
    out = np.full((h, w, 2), np.nan, np.float32)
    out[yd[ok].astype(np.int64), xd[ok].astype(np.int64)] = -f[ok]
    hole = ~np.isfinite(out).all(axis=2)
    if hole.any() and not hole.all():
        _, (iy, ix) = ndimage.distance_transform_edt(hole, return_indices=True)
        out = out[iy, ix]
    return out


# ---------------------------------------------------------------- methods ---


def _propagated_in_local_ids(
    init: np.ndarray, propagated: np.ndarray | None
) -> tuple[np.ndarray | None, dict[int, int]]:
    """Express propagated global ids in the current frame's layer indices."""
    if propagated is None:
        return None, {}
    _, mapping = temporal.match_to_previous(init, propagated)
    inverse = {g: loc for loc, g in mapping.items()}
    out = np.full(propagated.shape, -1, np.int32)
    for g, loc in inverse.items():
        out[propagated == g] = loc
    return out, mapping


def _robust_threshold(residuals: np.ndarray, floor: float, scale: float | None) -> float:
    """Truncation of the MRF's flow cost: ``max(floor, scale * 1.4826 * median r_best)``.

    ``r_best`` is each pixel's residual under its best layer; 1.4826 times its
    median is a robust (MAD-style) estimate of the flow-plus-model error, so
    the truncation grows where the parametric motions fit real scenes loosely
    (parallax, non-rigid objects) and stays at `floor` on clean data.
    """
    if scale is None:
        return floor
    best = np.nanmin(np.where(np.isfinite(residuals), residuals, np.inf), axis=0)
    best = best[np.isfinite(best)]
    if best.size == 0:
        return floor
    return max(floor, scale * 1.4826 * float(np.median(best)))


def _kmeans_layers(flow: np.ndarray, k: int, model: str, rng: np.random.Generator):
    """Layers from k-means of the flow: one motion fitted to each cluster."""
    from motion4d.segment.flow_cluster import kmeans_flow
    from motion4d.segment.motion_layers import (
        MotionLayers,
        fit_affine_flow,
        fit_homography_flow,
    )

    labels = kmeans_flow(flow, k, rng=rng)
    fit = fit_affine_flow if model == "affine" else fit_homography_flow
    motions, keep = [], []
    for c in range(k):
        m = fit(flow, labels == c)
        if m is not None:
            motions.append(m)
            keep.append(c)
    if not motions:
        h, w = flow.shape[:2]
        return MotionLayers(
            np.full((h, w), -1, np.int32),
            np.zeros((0, 3, 3)),
            np.zeros((0, h, w), np.float32),
            model,
            message="no cluster",
        )
    lut = np.full(k + 1, -1, np.int32)
    lut[np.array(keep)] = np.arange(len(keep))
    motions = np.stack(motions)
    return MotionLayers(lut[labels], motions, motion_residuals(flow, motions), model)


def _border_majority(labels: np.ndarray, num_labels: int) -> int:
    """Label with the most pixels on the frame border (the background)."""
    border = np.concatenate([labels[0], labels[-1], labels[1:-1, 0], labels[1:-1, -1]])
    border = border[border >= 0]
    return int(np.argmax(np.bincount(border, minlength=num_labels)))


def _match_clusters(labels: np.ndarray, reference: np.ndarray, num_labels: int) -> np.ndarray:
    """Permute cluster ids 0..K-1 of `labels` to agree most with `reference` (Hungarian)."""
    from scipy.optimize import linear_sum_assignment

    ok = (labels >= 0) & (reference >= 0)
    overlap = np.zeros((num_labels, num_labels))
    np.add.at(overlap, (labels[ok], reference[ok]), 1.0)
    rows, cols = linear_sum_assignment(-overlap)
    lut = np.arange(num_labels)
    lut[rows] = cols
    return np.where(labels >= 0, lut[np.maximum(labels, 0)], -1).astype(np.int32)


def _layer_motion_cost(
    flow: np.ndarray,
    labels: np.ndarray,
    homography: np.ndarray,
    *,
    min_sigma: float,
    max_cost: float,
) -> np.ndarray:
    """Gaussian negative log-likelihood (nats) of the flow under each layer's motion.

    Background layers (``homography[k]``) get a homography, the camera motion of
    a planar or distant surface; the others an affine motion (Wang & Adelson).
    Each layer's per-axis noise variance is estimated robustly from its own
    residuals: for an isotropic 2-D Gaussian ``r^2 / s^2`` is chi-square with 2
    degrees of freedom, whose median is 2 ln 2, so ``s^2 = median(r^2) / (2 ln 2)``
    (floored at `min_sigma`^2, the flow's precision). A layer that fits loosely
    (parallax, a non-rigid object) thus gets a wider likelihood instead of a
    hard truncation; the cost is clipped at `max_cost`.
    """
    from motion4d.segment.motion_layers import fit_affine_flow, fit_homography_flow

    h, w = labels.shape
    num_labels = len(homography)
    out = np.full((num_labels, h, w), max_cost, np.float64)
    for k in range(num_labels):
        mask = labels == k
        if mask.sum() < 50:
            continue
        fit = fit_homography_flow if homography[k] else fit_affine_flow
        model = fit(flow, mask)
        if model is None:
            continue
        r2 = motion_residuals(flow, model[None])[0] ** 2
        sel = mask & np.isfinite(r2)
        if not sel.any():
            continue
        s2 = max(float(np.median(r2[sel])) / (2.0 * np.log(2.0)), min_sigma**2)
        nll = r2 / (2.0 * s2) + np.log(2.0 * np.pi * s2)
        out[k] = np.minimum(np.where(np.isfinite(nll), nll, max_cost), max_cost)
    # truncation before the shift: a pixel no layer explains (an outlier of every
    # motion) costs the same under all of them, and colour and smoothness decide
    return out - out.min(axis=0, keepdims=True)


def _kmeans_init(motion: np.ndarray, num_labels: int, rng: np.random.Generator) -> np.ndarray:
    """K-means of each frame's flow, ids kept over time, the background as label 0."""
    from motion4d.segment.flow_cluster import kmeans_flow

    nt, h, w = motion.shape[:3]
    out = np.full((nt, h, w), -1, np.int32)
    for t in range(nt):
        lab = kmeans_flow(motion[t], num_labels, rng=rng)
        if t == 0:
            bg = _border_majority(lab, num_labels)
            lut = np.arange(num_labels)
            lut[[0, bg]] = lut[[bg, 0]]
            lab = np.where(lab >= 0, lut[np.maximum(lab, 0)], -1)
        else:
            ref = temporal.propagate_labels(out[t - 1], motion[t - 1])
            lab = _match_clusters(lab, ref, num_labels)
        out[t] = lab
    return out


def _merge_similar_layers(
    layers: np.ndarray,
    motion: np.ndarray,
    *,
    noise_factor: float = 2.0,
    min_distance: float = 0.5,
    num_frames: int = 8,
) -> np.ndarray:
    """Merge layers whose motions predict the same flow (Wang & Adelson's merging).

    A homography is fitted to each layer on up to `num_frames` frames spread
    over the video. Two layers move as one when, on the pixels of both, the
    flows their two motions predict differ (median distance over the pixels,
    then over the frames) by less than ``max(min_distance, noise_factor * r)``
    pixels, r being the larger of the two layers' median fitting residuals: a
    difference their own fitting noise explains. The closest pair merges first
    and the test repeats until no pair passes, so over-clustering the flow
    splits nothing that moves as one.
    """
    from motion4d.segment.motion_layers import fit_homography_flow, predicted_flow

    nt, h, w = motion.shape[:3]
    frames = np.unique(np.linspace(0, nt - 1, min(nt, num_frames)).round().astype(int))
    out = layers.copy()
    while True:
        ids = [int(i) for i in np.unique(out[out >= 0])]
        fits = {}
        for i in ids:
            for t in frames:
                mask = out[t] == i
                model = fit_homography_flow(motion[t], mask) if mask.sum() >= 50 else None
                if model is not None:
                    pred = predicted_flow(model, h, w)
                    r = np.linalg.norm(pred - motion[t], axis=-1)[mask]
                    fits[i, t] = (pred, float(np.nanmedian(r)))
        best, best_margin = None, 0.0
        for a, i in enumerate(ids):
            for j in ids[a + 1 :]:
                dists, noise = [], []
                for t in frames:
                    if (i, t) not in fits or (j, t) not in fits:
                        continue
                    union = (out[t] == i) | (out[t] == j)
                    d = np.linalg.norm(fits[i, t][0] - fits[j, t][0], axis=-1)[union]
                    dists.append(float(np.nanmedian(d)))
                    noise.append(max(fits[i, t][1], fits[j, t][1]))
                if not dists:
                    continue
                limit = max(min_distance, noise_factor * float(np.median(noise)))
                margin = float(np.median(dists)) / limit
                if margin < 1.0 and (best is None or margin < best_margin):
                    best, best_margin = (i, j), margin
        if best is None:
            return out
        out[out == best[1]] = best[0]


def _apply_merges(layers: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Carry the merges found on a subsampled copy (`before` -> `after`) to `layers`.

    The merged ids are renumbered 0, 1, ... in their order (0 stays first).
    """
    lut = np.arange(int(layers.max()) + 1)
    sel = before >= 0
    lut[before[sel]] = after[sel]
    _, lut = np.unique(lut, return_inverse=True)
    return np.where(layers >= 0, lut[np.maximum(layers, 0)], -1).astype(np.int32)


def _group_layers(layers: np.ndarray, motion: np.ndarray, num_groups: int) -> np.ndarray:
    """Look-up table layer id -> group: 0 the background, 1.. the kept objects.

    `select_objects` keeps the ``num_groups - 1`` most object-like layers; the
    others, camera-induced layers of the background, all map to group 0.
    """
    num = int(layers.max()) + 1
    if num <= 0:
        return np.zeros(1, np.int32)
    kept = select_objects(_name_layers(layers), motion, num_groups)
    sel = layers >= 0
    pairs = np.zeros((num, int(kept.max()) + 1), np.int64)
    np.add.at(pairs, (layers[sel], kept[sel]), 1)
    target = pairs.argmax(axis=1)
    objects = [g for g in np.unique(target) if g != 0]
    remap = {0: 0, **{int(g): n + 1 for n, g in enumerate(objects)}}
    return np.array([remap[int(g)] for g in target], np.int32)


def _near_boundaries(labels: np.ndarray, radius: int) -> np.ndarray:
    """Pixels within `radius` pixels of a boundary between two labels."""
    edge = np.zeros(labels.shape, bool)
    edge[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    edge[:, :-1] |= labels[:, 1:] != labels[:, :-1]
    edge[1:] |= labels[1:] != labels[:-1]
    edge[:-1] |= labels[1:] != labels[:-1]
    if not edge.any():
        return edge
    return ndimage.distance_transform_edt(~edge) <= radius


def _method_graphcut(
    frames: np.ndarray,
    flows: np.ndarray,
    motion: np.ndarray,
    *,
    num_layers: int | None,
    rng: np.random.Generator,
    background_layers: int = 3,
    smoothness: float = 50.0,
    color_weight: float = 1.0,
    temporal_weight: float = 1.0,
    num_iter: int = 3,
    tol: float = 1e-3,
    min_sigma: float = 0.25,
    max_cost: float = 10.0,
    refine: bool = True,
    max_cycles: int = 1,
    band: int | None = 32,
) -> np.ndarray:
    """Motion + appearance Potts MRF (GrabCut-style) from k-means layers.

    The flow of each frame is clustered into ``K - 1 + background_layers``
    layers (k-means, identities kept along the flow); `select_objects` names the
    ``K - 1`` most object-like of them the objects and the others, the
    camera-induced layers of a scene that one homography does not describe
    (parallax between near and far surfaces, reflections), the background. The
    MRF then labels pixels with the K groups: a group's motion cost is the
    lowest of its layers' costs (a homography per background layer, an affine
    motion per object), plus a colour GMM per group over the video and the
    labels propagated from the previous frame, with GrabCut's contrast-sensitive
    Potts weights, by alpha-expansion.

    Layers that one motion describes are merged first (`_merge_similar_layers`),
    so the extra clusters split nothing that moves as one. The MRF runs
    GrabCut iterations (colour models re-fitted to the previous labels) until
    fewer than a fraction `tol` of the pixels change label, at most `num_iter`,
    as multilevel banded graph cuts (Lombaert et al., ICCV 2005): on
    frames longer than 480 pixels the first pass runs on the grid of about 320
    pixels, and each later pass at full resolution relabels only the pixels
    within `band` pixels of a boundary; ``band=None`` relabels every pixel at
    full resolution in every pass.
    """
    background_layers = check_int(background_layers, "background_layers", minimum=1)
    # counting and merging layers needs the motions of regions, not every pixel:
    # both run on a grid of about 320 pixels along the longer side (flow
    # vectors keep their pixel units, so residual thresholds are unchanged)
    stride = max(1, round(max(motion.shape[1:3]) / 320))
    coarse = motion[:, ::stride, ::stride]
    if num_layers is None:
        found = motion_layers(coarse[len(motion) // 2], rng=rng)
        k = max(2, len(found.motions)) if found else 2
    else:
        k = num_layers
    num_sub = k - 1 + int(background_layers)
    sub = _kmeans_init(motion, num_sub, rng)
    merged = _merge_similar_layers(sub[:, ::stride, ::stride], coarse)
    sub = _apply_merges(sub, sub[:, ::stride, ::stride], merged)
    group = _group_layers(sub, motion, k)
    seg = np.where(sub >= 0, group[np.maximum(sub, 0)], -1)
    if not refine or k < 2:
        return seg
    k = int(group.max()) + 1
    passes = {
        "group": group,
        "num_groups": k,
        "rng": rng,
        "smoothness": smoothness,
        "color_weight": color_weight,
        "temporal_weight": temporal_weight,
        "min_sigma": min_sigma,
        "max_cost": max_cost,
        "max_cycles": max_cycles,
    }
    num_iter = int(num_iter)
    if num_iter > 0 and stride > 1 and band is not None:
        # multilevel banded graph cuts: the first pass on the coarse grid, the
        # others at full resolution near the boundaries it found
        h, w = frames.shape[1:3]
        cseg, csub = _grabcut_pass(
            resize_images(frames, coarse.shape[1:3]),
            coarse,
            coarse[:-1] / stride,
            seg[:, ::stride, ::stride],
            sub[:, ::stride, ::stride],
            band=None,
            **passes,
        )
        seg = resize_images(cseg, (h, w), nearest=True)
        sub = resize_images(csub, (h, w), nearest=True)
        num_iter -= 1
        first_band, done = band, 1
    else:
        first_band, done = None, 0
    for it in range(num_iter):
        prev = seg
        seg, sub = _grabcut_pass(
            frames, motion, flows, seg, sub, band=band if it > 0 else first_band, **passes
        )
        if done + it > 0 and (seg != prev).mean() < tol:
            break  # converged: GrabCut iterates until the labels settle
    return seg


def _grabcut_pass(
    frames: np.ndarray,
    motion: np.ndarray,
    flows: np.ndarray,
    seg: np.ndarray,
    sub: np.ndarray,
    *,
    group: np.ndarray,
    num_groups: int,
    band: int | None,
    rng: np.random.Generator,
    smoothness: float,
    color_weight: float,
    temporal_weight: float,
    min_sigma: float,
    max_cost: float,
    max_cycles: int,
) -> tuple[np.ndarray, np.ndarray]:
    """One GrabCut iteration of `_method_graphcut` over the video: groups and layers.

    The colour GMMs are fitted to `seg`; every frame is then relabelled by
    alpha-expansion (only within `band` pixels of the boundaries of `seg` when
    `band` is given), and each pixel moves to the best layer of its new group.
    """
    from motion4d.segment.graphcut import (
        alpha_expansion,
        gmm_color_cost,
        grabcut_weights,
        temporal_data_cost,
    )

    k = num_groups
    homography = group == 0
    color = gmm_color_cost(frames, seg, k, rng=rng) if color_weight > 0 else None
    out = np.empty_like(seg)
    sub = sub.copy()
    for t in range(len(frames)):
        layer_cost = _layer_motion_cost(
            motion[t], sub[t], homography, min_sigma=min_sigma, max_cost=max_cost
        )
        cost = np.stack([layer_cost[group == g].min(axis=0) for g in range(k)])
        if color is not None:
            cost = cost + color_weight * color[:, t]
        if t > 0 and temporal_weight > 0:
            prop = temporal.propagate_labels(out[t - 1], flows[t - 1])
            cost = cost + temporal_weight * temporal_data_cost(prop, k)
        init = np.where(seg[t] >= 0, seg[t], np.argmin(cost, axis=0))
        res = alpha_expansion(
            cost,
            grabcut_weights(frames[t]),
            smoothness=smoothness,
            labels=init,
            max_cycles=max_cycles,
            free=None if band is None else _near_boundaries(init, band),
        )
        out[t] = res.labels
        # each pixel moves to the cheapest layer of its new group
        masked = np.where(group[:, None, None] == out[t][None], layer_cost, np.inf)
        sub[t] = np.argmin(masked, axis=0)
    return out, sub


def _method_graphcut_layers(
    frames: np.ndarray,
    flows: np.ndarray,
    motion: np.ndarray,
    *,
    num_layers: int | None,
    rng: np.random.Generator,
    model: str = "affine",
    threshold: float = 1.0,
    smoothness: float = 2.0,
    color_weight: float = 0.3,
    temporal_weight: float = 0.5,
    refine: bool = True,
    init: str = "layers",
    scale: float | None = None,
) -> np.ndarray:
    from motion4d.segment.graphcut import refine_labels

    if init not in ("layers", "kmeans"):
        raise ValueError(f"init must be 'layers' or 'kmeans'; got {init!r}")

    nt = len(frames)
    out = np.full(frames.shape[:3], -1, np.int32)
    prev_motions = None
    prev_labels = None
    next_id = 0
    for t in range(nt):
        flow = motion[t]
        if init == "kmeans":
            layers = _kmeans_layers(flow, 2 if num_layers is None else num_layers, model, rng)
        else:
            layers = motion_layers(
                flow,
                num_layers=num_layers,
                model=model,
                threshold=threshold,
                init_motions=prev_motions,
                rng=rng,
            )
        if not layers:
            prev_motions, prev_labels = None, None
            continue
        labels = layers.labels
        propagated = None
        if prev_labels is not None and t > 0:
            step = flows[t - 1]
            propagated = temporal.propagate_labels(prev_labels, step)
        local_prop, _ = _propagated_in_local_ids(labels, propagated)
        if refine:
            res = refine_labels(
                frames[t],
                layers.residuals,
                labels,
                threshold=_robust_threshold(layers.residuals, threshold, scale),
                smoothness=smoothness,
                color_weight=color_weight,
                propagated=local_prop,
                temporal_weight=temporal_weight,
            )
            labels = res.labels
        # this frame's motions seed the next frame's layers (temporal continuation)
        prev_motions = layers.motions
        if propagated is not None:
            glob, mapping = temporal.match_to_previous(labels, propagated, next_id=next_id)
        else:
            glob, mapping = temporal.match_to_previous(
                labels, np.full_like(labels, -1), next_id=next_id
            )
        next_id = max([next_id, *(v + 1 for v in mapping.values())])
        out[t] = glob
        prev_labels = glob
    return out


def _method_layers(frames, flows, motion, *, num_layers, rng, model="affine", **options):
    out = np.full(frames.shape[:3], -1, np.int32)
    prev = None
    for t in range(len(frames)):
        layers = motion_layers(
            motion[t], num_layers=num_layers, model=model, init_motions=prev, rng=rng, **options
        )
        if layers:
            out[t] = layers.labels
            prev = layers.motions
    return out


def _method_layers_homography(frames, flows, motion, *, num_layers, rng, **options):
    return _method_layers(
        frames, flows, motion, num_layers=num_layers, rng=rng, model="homography", **options
    )


def _method_dominant(frames, flows, motion, *, num_layers, rng, model="homography", **options):
    from motion4d.segment.dominant import dense_assignment, dominant_motions

    out = np.full(frames.shape[:3], -1, np.int32)
    for t in range(len(frames)):
        nxt = t + 1 if t + 1 < len(frames) else t - 1
        dom = dominant_motions(
            frames[t], frames[nxt], model=model, num_motions=num_layers, rng=rng, **options
        )
        if dom:
            out[t], _ = dense_assignment(frames[t], frames[nxt], dom.motions)
    return out


def _method_ncut(frames, flows, motion, *, num_layers, rng, window=3, **options):
    from motion4d.segment.ncut import ncut_frames

    k = 2 if num_layers is None else num_layers
    out = np.empty(frames.shape[:3], np.int32)
    for start in range(0, len(frames), int(window)):
        stop = min(start + int(window), len(frames))
        out[start:stop] = ncut_frames(frames[start:stop], motion[start:stop], k, rng=rng, **options)
    return out


def _method_kmeans(frames, flows, motion, *, num_layers, rng, use_position=False, **options):
    from motion4d.segment.flow_cluster import kmeans_flow

    k = 2 if num_layers is None else num_layers
    return np.stack(
        [kmeans_flow(m, k, use_position=use_position, rng=rng, **options) for m in motion]
    )


def _method_kmeans_xy(frames, flows, motion, *, num_layers, rng, **options):
    return _method_kmeans(
        frames, flows, motion, num_layers=num_layers, rng=rng, use_position=True, **options
    )


def _method_meanshift(frames, flows, motion, *, num_layers, rng, **options):
    from motion4d.segment.flow_cluster import mean_shift_flow

    return np.stack([mean_shift_flow(m, max_layers=num_layers, rng=rng, **options) for m in motion])


def _dis_flow(image0: np.ndarray, image1: np.ndarray) -> np.ndarray:
    import cv2

    g0 = (np.clip(check_image(image0, gray=True), 0, 1) * 255 + 0.5).astype(np.uint8)
    g1 = (np.clip(check_image(image1, gray=True), 0, 1) * 255 + 0.5).astype(np.uint8)
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    return dis.calc(g0, g1, None).astype(np.float32)


def _method_naive(
    frames, flows, motion, *, num_layers, rng, threshold=3.0, ransac_threshold=1.0, step=8
):
    """DIS flow, RANSAC homography camera motion, thresholded residual, largest component.

    `ransac_threshold` (pixels) separates the homography's inliers on a grid of
    flow samples every `step` pixels; pixels whose flow departs from it by more
    than `threshold` pixels are moving, and the largest connected moving
    region is the object.
    """
    from motion4d.geometry import HomographyModel, ransac

    nt, h, w = frames.shape[:3]
    out = np.zeros((nt, h, w), np.int32)
    for t in range(nt):
        nxt = t + 1 if t + 1 < nt else t - 1
        flow = _dis_flow(frames[t], frames[nxt])
        ys, xs = np.mgrid[0:h:step, 0:w:step]
        src = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float64)
        dst = src + flow[ys.ravel(), xs.ravel()].astype(np.float64)
        fit = ransac(src, dst, HomographyModel, threshold=ransac_threshold, rng=rng)
        if not fit:
            continue
        res = motion_residuals(flow, np.asarray(fit.model.matrix)[None])[0]
        moving = res > threshold
        lab, count = ndimage.label(moving)
        if count:
            sizes = np.bincount(lab.ravel())[1:]
            out[t][lab == 1 + int(np.argmax(sizes))] = 1
    return out


VIDEO_METHODS: Registry[Callable[..., np.ndarray]] = Registry("video segmentation method")
"""Registered dense video segmentation methods in listing order; the first is the default.

Each function is called as ``function(frames, flows, motion, *, num_layers, rng, **options)
-> labels`` with frames (T, H, W, 3) float32, flows (T-1, H, W, 2), motion (T, H, W, 2)
(forward flow, and for the last frame the negated backward flow), and labels (T, H, W) int
with arbitrary ids. ``meta["needs_flow"]`` says whether `segment_video` must estimate dense
flow for it.
"""


def _register(name: str, function: Callable, summary: str, needs_flow: bool = True) -> None:
    VIDEO_METHODS.register(name, function, summary=summary, needs_flow=needs_flow)


_register(
    "graphcut",
    _method_graphcut,
    "k-means layers merged and grouped (objects, multi-layer background), GrabCut-style MRF",
)
_register(
    "graphcut-layers",
    _method_graphcut_layers,
    "affine layers refined by a contrast-sensitive Potts MRF (alpha-expansion), temporal prior",
)
_register("layers", _method_layers, "Wang-Adelson affine motion layers (1994)")
_register("layers-homography", _method_layers_homography, "Wang-Adelson layers, homographies")
_register(
    "dominant",
    _method_dominant,
    "sequential RANSAC homographies on tracked corners, photometric dense assignment",
    needs_flow=False,
)
_register("ncut", _method_ncut, "normalized cuts on a spatio-temporal graph (Shi & Malik)")
_register("kmeans", _method_kmeans, "k-means of the flow (u, v) (naive baseline)")
_register("kmeans-xy", _method_kmeans_xy, "k-means of (u, v, x, y) (naive baseline)")
_register("meanshift", _method_meanshift, "mean-shift of the flow (u, v) (naive baseline)")
_register(
    "naive",
    _method_naive,
    "DIS flow, RANSAC homography camera motion, residual threshold, largest component (floor)",
    needs_flow=False,
)


# ------------------------------------------------------------- top level ---


def _check_frames(frames: Iterable[np.ndarray] | np.ndarray) -> np.ndarray:
    arr = frames if isinstance(frames, np.ndarray) else list(frames)
    if len(arr) < 2:
        raise ValueError(f"frames must hold at least 2 frames; got {len(arr)}")
    out = []
    for t, frame in enumerate(arr):
        img = check_image(frame, f"frames[{t}]", min_size=8)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        if out and img.shape != out[0].shape:
            raise ValueError(
                f"frames change size: frames[0] is {out[0].shape[1]}x{out[0].shape[0]}, "
                f"frames[{t}] is {img.shape[1]}x{img.shape[0]}"
            )
        out.append(img)
    return np.stack(out)


def _name_layers(labels: np.ndarray) -> np.ndarray:
    """Background (most border pixels) becomes 0, the others 1.. by decreasing area."""
    ids = np.unique(labels[labels >= 0])
    if len(ids) == 0:
        return labels.astype(np.int32)
    border = np.concatenate(
        [labels[:, 0, :], labels[:, -1, :], labels[:, 1:-1, 0], labels[:, 1:-1, -1]], axis=1
    ).ravel()
    border_count = np.array([np.count_nonzero(border == i) for i in ids])
    area = np.array([np.count_nonzero(labels == i) for i in ids])
    bg = int(np.argmax(border_count + area / (area.sum() + 1.0)))
    rest = [i for i in np.argsort(-area, kind="stable") if i != bg]
    lut = {int(ids[bg]): 0}
    lut.update({int(ids[i]): n + 1 for n, i in enumerate(rest)})
    out = np.full(labels.shape, -1, np.int32)
    for old, new in lut.items():
        out[labels == old] = new
    return out


def _border_band(shape: tuple[int, int], fraction: float = 0.05) -> np.ndarray:
    h, w = shape
    b = max(1, round(fraction * min(h, w)))
    band = np.zeros((h, w), bool)
    band[:b] = band[-b:] = True
    band[:, :b] = band[:, -b:] = True
    return band


def select_objects(labels: np.ndarray, motion: np.ndarray, num_layers: int) -> np.ndarray:
    """Keep the background and the ``num_layers - 1`` most object-like layers.

    The background is named as in `segment_video` (most border pixels). Every
    other layer scores ``contrast * persistence * max(0, 1 - border)``:
    `contrast` is the median distance (pixels) between its flow and the flow the
    background's motion (a homography fitted to the background's flow in each
    frame) predicts on it, `persistence` the fraction of frames it appears in,
    and `border` how concentrated it is in the frame's border band relative to
    a layer spread uniformly (1). Camera-induced layers (parallax, reflections,
    surfaces split off the background) move nearly like the background or hug
    the frame border; independently moving objects do neither. The other layers
    join the background.

    Parameters
    ----------
    labels : ndarray of shape (T, H, W), int
        Layers with identities consistent over time (-1 = unlabelled).
    motion : ndarray of shape (T, H, W, 2)
        Flow of every frame.
    num_layers : int
        Layers to keep, background included.

    Returns
    -------
    ndarray of shape (T, H, W), int32
        The same ids, with the dropped layers set to the background id.
    """
    from motion4d.segment.motion_layers import fit_homography_flow

    named = _name_layers(labels)
    ids = np.unique(named[named > 0])
    if len(ids) <= num_layers - 1:
        return labels.astype(np.int32)
    nt = len(labels)
    band = _border_band(labels.shape[1:])
    band_frac = band.mean()
    contrast = {int(i): [] for i in ids}
    bg_models = []
    for t in range(nt):
        m = fit_homography_flow(motion[t], named[t] == 0)
        bg_models.append(m)
        if m is None:
            continue
        res = motion_residuals(motion[t], m[None])[0]
        for i in ids:
            sel = named[t] == i
            if sel.any():
                contrast[int(i)].append(float(np.nanmedian(res[sel])))
    scores = {}
    for i in ids:
        sel = named == i
        frames_in = sel.any(axis=(1, 2)).mean()
        border = (sel & band[None]).sum() / max(sel.sum(), 1) / band_frac
        c = float(np.median(contrast[int(i)])) if contrast[int(i)] else 0.0
        scores[int(i)] = c * frames_in * max(0.0, 1.0 - border)
    keep = sorted(scores, key=scores.get, reverse=True)[: num_layers - 1]
    out = named.copy()
    out[(named > 0) & ~np.isin(named, keep)] = 0
    return out


def estimate_video_flows(
    frames: np.ndarray,
    *,
    method: str | None = None,
    max_side: int | None = 320,
    progress: Callable[[Iterable], Iterable] | None = None,
) -> np.ndarray:
    """Dense flow between consecutive frames, estimated at most `max_side` pixels wide.

    Frames larger than `max_side` on their longer side are downsampled for the
    flow, which is upsampled (bilinear, vectors rescaled) back to the frame
    size: the segmentation needs the motion of regions, not sub-pixel detail,
    and the cost of the variational flow then stays bounded per frame.

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3), float32
    method : str, optional
        A key of `motion4d.flow.METHODS` (its default when None).
    max_side : int or None, default 320
    progress : callable, optional
        Wraps the iterable of frame pairs.

    Returns
    -------
    ndarray of shape (T-1, H, W, 2), float32
    """
    import cv2

    from motion4d.flow import estimate_flow

    video = np.asarray(frames, np.float32)
    nt, h, w = video.shape[:3]
    hs, ws = fit_size(h, w, max_side)
    small = resize_images(video, (hs, ws))
    pairs: Iterable = range(nt - 1)
    if progress is not None:
        pairs = progress(pairs)
    out = np.empty((nt - 1, h, w, 2), np.float32)
    scale = np.array([w / ws, h / hs], np.float32)
    for t in pairs:
        f = estimate_flow(small[t], small[t + 1], method=method)
        if (hs, ws) != (h, w):
            f = cv2.resize(f, (w, h), interpolation=cv2.INTER_LINEAR) * scale
        out[t] = f
    return out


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
    """
    start = time.perf_counter()
    spec = VIDEO_METHODS.get(method)
    name = spec.name
    video = _check_frames(frames)
    nt, h, w = video.shape[:3]
    hs, ws = fit_size(h, w, max_side)
    if num_layers is not None:
        # at most one layer per 12 x 12 pixels of the working frame
        num_layers = check_int(num_layers, "num_layers", minimum=1, maximum=max(1, hs * ws // 144))
    if flows is not None:
        fl = np.asarray(flows)
        if fl.shape != (nt - 1, h, w, 2):
            raise ValueError(f"flows must have shape {(nt - 1, h, w, 2)}; got {fl.shape}")
        fl = np.stack([check_flow(f, "flows") for f in fl])
    work = resize_images(video, (hs, ws))
    if flows is not None:
        fl = resize_images(np.nan_to_num(fl), (hs, ws)) * np.array([ws / w, hs / h], np.float32)
    elif spec.meta["needs_flow"]:
        fl = estimate_video_flows(
            work, method=flow_method, max_side=flow_max_side, progress=progress
        )
    else:
        fl = np.zeros((nt - 1, hs, ws, 2), np.float32)
    motion = np.concatenate([fl, backward_flow_from_forward(fl[-1])[None]], axis=0)
    gen = np.random.default_rng(rng)
    raw = spec.function(work, fl, motion, num_layers=num_layers, rng=gen, **options)
    raw = np.asarray(raw, np.int32)
    raw = temporal.relabel_video(raw, fl)
    if num_layers is not None:
        raw = select_objects(raw, motion, num_layers)
    labels = _name_layers(raw)
    labels = resize_images(labels, (h, w), nearest=True).astype(np.int32)
    seconds = time.perf_counter() - start
    message = "" if (labels >= 0).any() else "no pixel could be assigned to a layer"
    return VideoSegmentation(labels, fl.astype(np.float32), name, seconds, message)
