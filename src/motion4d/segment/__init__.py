"""Motion segmentation: of feature trajectories, and of every pixel of a video.

Trajectories: `segment_tracks` runs any method of the `METHODS` registry (the default,
``"ssc"``, Sparse Subspace Clustering, first) on `Tracks` or a 2F x N measurement matrix;
`misclassification_error` scores a result against ground truth with the best (Hungarian)
matching of clusters to groups.

Dense video: `segment_video` runs any method of `VIDEO_METHODS` (default ``"graphcut"``:
Potts alpha-expansion over motion, colour and temporal costs) on a list of frames;
`evaluate_masks` scores label maps (IoU with Hungarian matching, boundary F-measure,
labelled fraction).

Internals (cost terms, affinities, the default pipeline's steps) stay in their modules:
`motion4d.segment.graphcut`, `.ssc`, `.subspace`, `.video_graphcut`, ...
"""

from __future__ import annotations

import importlib
from typing import Any

# Public names and the module that defines each; a module is imported on first use, so
# `segment-tracks` does not pay for the dense-video modules' scipy.ndimage / scipy.linalg
# imports (benchmarks/startup.py).
_EXPORTS = {
    "Articulation": "articulated",
    "detect_articulation": "articulated",
    "DOMINANT_MODELS": "dominant",
    "DominantMotions": "dominant",
    "dominant_motions": "dominant",
    "kmeans_flow": "flow_cluster",
    "mean_shift_flow": "flow_cluster",
    "ExpansionResult": "graphcut",
    "alpha_expansion": "graphcut",
    "refine_labels": "graphcut",
    "select_objects": "layer_naming",
    "prune_layers": "layer_support",
    "static_regions": "layer_support",
    "segment_lsa": "lsa",
    "MaskScores": "mask_metrics",
    "UNLABELLED": "mask_metrics",
    "boundary_f_measure": "mask_metrics",
    "evaluate_masks": "mask_metrics",
    "foreground_mask": "mask_metrics",
    "iou": "mask_metrics",
    "iou_matrix": "mask_metrics",
    "labelled_fraction": "mask_metrics",
    "match_layers": "mask_metrics",
    "best_match_labels": "metrics",
    "confusion_matrix": "metrics",
    "misclassification_error": "metrics",
    "LAYER_MODELS": "motion_layers",
    "MotionLayers": "motion_layers",
    "motion_layers": "motion_layers",
    "ncut_frames": "ncut",
    "segment_ransac": "ransac",
    "SpriteModel": "sprites",
    "compose_sprites": "sprites",
    "fit_sprites": "sprites",
    "segment_ssc": "ssc",
    "SegmentationResult": "subspace",
    "estimate_num_motions": "subspace",
    "measurement_matrix": "subspace",
    "segment_costeira_kanade": "subspace",
    "segment_kmeans": "subspace",
    "segment_rsim": "subspace",
    "segment_sim": "subspace",
    "spectral_clustering": "subspace",
    "relabel_video": "temporal",
    "METHODS": "trajectories",
    "SubspaceSegmenter": "trajectories",
    "segment_tracks": "trajectories",
    "VIDEO_METHODS": "video",
    "VideoSegmentation": "video",
    "segment_video": "video",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
