"""Applications built on motion4d's flow, tracks, motion models and layers.

Video stabilization (`stabilize_video`, L1-optimal or Gaussian camera paths) with its
metrics (`evaluate_stabilization`); object removal (`remove_object`) by motion-layer
background mosaics; motion-compensated compression (`compress_video`); MPEG-7-style motion
descriptions (`describe_segments`); object retrieval in video (`build_index`, `query_index`).
"""

from motion4d.apps.camera_path import (
    PATH_MODELS,
    crop_window,
    cumulative_path,
    gaussian_path_updates,
    l1_optimal_updates,
    limit_to_crop,
)
from motion4d.apps.compress import (
    CODEC_VERSION,
    PREDICTIONS,
    CompressionResult,
    FrameStats,
    block_motion,
    compress_video,
    decompress_video,
    motion_compensate,
    read_codec_header,
)
from motion4d.apps.metadata import (
    MotionInterval,
    SegmentDescription,
    VideoDescription,
    describe_segments,
    find_segments,
)
from motion4d.apps.metadata_io import (
    DESCRIPTION_SCHEMA,
    DESCRIPTION_VERSION,
    read_description,
    validate_description,
    write_description,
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
from motion4d.apps.retrieval import (
    INDEX_VERSION,
    QueryHit,
    VideoIndex,
    average_precision,
    build_index,
    load_index,
    query_index,
    save_index,
)
from motion4d.apps.stabilization_metrics import (
    StabilizationMetrics,
    border_mask,
    evaluate_stabilization,
    largest_valid_rectangle,
    low_frequency_ratio,
    path_acceleration,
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
    "CODEC_VERSION",
    "DESCRIPTION_SCHEMA",
    "DESCRIPTION_VERSION",
    "INDEX_VERSION",
    "INPAINT_METHODS",
    "MOTION_MODELS",
    "PATH_MODELS",
    "PREDICTIONS",
    "SMOOTHING",
    "CameraMotionEstimator",
    "CompressionResult",
    "FrameStats",
    "MotionInterval",
    "ObjectRemover",
    "QueryHit",
    "RemovedFrame",
    "SegmentDescription",
    "StabilizationMetrics",
    "StabilizeParams",
    "StabilizedFrame",
    "Stabilizer",
    "VideoDescription",
    "VideoIndex",
    "average_precision",
    "block_motion",
    "border_mask",
    "build_index",
    "compress_video",
    "crop_window",
    "cumulative_path",
    "decompress_video",
    "describe_segments",
    "evaluate_stabilization",
    "find_segments",
    "gaussian_path_updates",
    "inpaint_frame",
    "l1_optimal_updates",
    "largest_valid_rectangle",
    "limit_to_crop",
    "load_index",
    "low_frequency_ratio",
    "motion_compensate",
    "path_acceleration",
    "query_index",
    "read_codec_header",
    "read_description",
    "read_masks",
    "remove_object",
    "remove_object_frames",
    "save_index",
    "stabilize_frames",
    "stabilize_video",
    "validate_description",
    "warp_frame",
    "write_description",
]
