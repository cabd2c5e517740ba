"""Adapters: the per-frame segmentation methods of `motion4d.segment` as video methods.

Each function has the `VIDEO_METHODS` signature ``(frames, flows, motion, *, num_layers,
rng, **options) -> labels`` (see `motion4d.segment.video`) and runs one method frame by
frame: Wang-Adelson layers (refined by a Potts MRF for ``graphcut-layers``), dominant
motions, normalized cuts, k-means and mean-shift of the flow.
"""

from __future__ import annotations

import numpy as np

from motion4d._validate import check_choice
from motion4d.segment import temporal
from motion4d.segment.motion_layers import (
    MotionLayers,
    fit_affine_flow,
    fit_homography_flow,
    motion_layers,
    motion_residuals,
)

__all__ = [
    "dominant_labels",
    "graphcut_layers_labels",
    "kmeans_labels",
    "kmeans_xy_labels",
    "layers_homography_labels",
    "layers_labels",
    "meanshift_labels",
    "ncut_labels",
]


def graphcut_layers_labels(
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
    """Wang-Adelson layers per frame, seeded by the previous motions, refined by a Potts MRF.

    The MRF (`motion4d.segment.graphcut.refine_labels`) adds a colour model of each layer
    and the labels propagated along the flow. ``init="kmeans"`` starts from k-means of the
    flow instead of the layers; ``scale`` truncates the flow cost at a robust multiple of
    the median residual instead of the fixed `threshold` (pixels).
    """
    from motion4d.segment.graphcut import refine_labels

    check_choice(init, ("layers", "kmeans"), "init")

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


def layers_labels(frames, flows, motion, *, num_layers, rng, model="affine", **options):
    """Wang-Adelson motion layers of each frame, seeded by the previous frame's motions."""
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


def layers_homography_labels(frames, flows, motion, *, num_layers, rng, **options):
    """`layers_labels` with homography motions."""
    return layers_labels(
        frames, flows, motion, num_layers=num_layers, rng=rng, model="homography", **options
    )


def dominant_labels(frames, flows, motion, *, num_layers, rng, model="homography", **options):
    """Sequential RANSAC dominant motions from tracked corners, dense photometric assignment."""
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


def ncut_labels(frames, flows, motion, *, num_layers, rng, window=3, **options):
    """Normalized cuts on spatio-temporal graphs of `window` frames (Shi & Malik 1998)."""
    from motion4d.segment.ncut import ncut_frames

    k = 2 if num_layers is None else num_layers
    out = np.empty(frames.shape[:3], np.int32)
    for start in range(0, len(frames), int(window)):
        stop = min(start + int(window), len(frames))
        out[start:stop] = ncut_frames(frames[start:stop], motion[start:stop], k, rng=rng, **options)
    return out


def kmeans_labels(frames, flows, motion, *, num_layers, rng, use_position=False, **options):
    """K-means of each frame's flow (u, v), or (u, v, x, y) with `use_position`."""
    from motion4d.segment.flow_cluster import kmeans_flow

    k = 2 if num_layers is None else num_layers
    return np.stack(
        [kmeans_flow(m, k, use_position=use_position, rng=rng, **options) for m in motion]
    )


def kmeans_xy_labels(frames, flows, motion, *, num_layers, rng, **options):
    """`kmeans_labels` on (u, v, x, y)."""
    return kmeans_labels(
        frames, flows, motion, num_layers=num_layers, rng=rng, use_position=True, **options
    )


def meanshift_labels(frames, flows, motion, *, num_layers, rng, **options):
    """Mean-shift of each frame's flow (u, v)."""
    from motion4d.segment.flow_cluster import mean_shift_flow

    return np.stack([mean_shift_flow(m, max_layers=num_layers, rng=rng, **options) for m in motion])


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
