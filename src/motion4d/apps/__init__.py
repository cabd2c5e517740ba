"""Applications built on motion4d's flow, tracks, motion models and layers.

Video stabilization (`stabilize_video`, L1-optimal or Gaussian camera paths) with its
metrics (`evaluate_stabilization`), and object removal (`remove_object`) by motion-layer
background mosaics.
"""

from motion4d.apps.camera_path import (
    PATH_MODELS,
    crop_window,
    cumulative_path,
    gaussian_path_updates,
    l1_optimal_updates,
    limit_to_crop,
)
from motion4d.apps.remove import (
    INPAINT_METHODS,
    ObjectRemover,
    RemovedFrame,
    inpaint_frame,
    read_masks,
    remove_object,
    remove_object_frames,
)
from motion4d.apps.stabilization_metrics import (
    StabilizationMetrics,
    border_mask,
    evaluate_stabilization,
    largest_valid_rectangle,
    low_frequency_ratio,
)
from motion4d.apps.stabilize import (
    BORDER_MODES,
    MOTION_MODELS,
    SMOOTHING,
    CameraMotionEstimator,
    StabilizedFrame,
    StabilizeParams,
    Stabilizer,
    stabilize_frames,
    stabilize_video,
    warp_frame,
)

__all__ = [
    "BORDER_MODES",
    "INPAINT_METHODS",
    "MOTION_MODELS",
    "PATH_MODELS",
    "SMOOTHING",
    "CameraMotionEstimator",
    "ObjectRemover",
    "RemovedFrame",
    "StabilizationMetrics",
    "StabilizeParams",
    "StabilizedFrame",
    "Stabilizer",
    "border_mask",
    "crop_window",
    "cumulative_path",
    "evaluate_stabilization",
    "gaussian_path_updates",
    "inpaint_frame",
    "l1_optimal_updates",
    "largest_valid_rectangle",
    "limit_to_crop",
    "low_frequency_ratio",
    "read_masks",
    "remove_object",
    "remove_object_frames",
    "stabilize_frames",
    "stabilize_video",
    "warp_frame",
]
