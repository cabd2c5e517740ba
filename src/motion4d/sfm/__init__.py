"""Structure from motion from photos and video (COLMAP through pycolmap), pose evaluation.

Needs the optional ``pycolmap`` (``pip install 'motion4d[sfm]'``).
"""

from motion4d.sfm._common import CAMERA_MODELS, SfMResult
from motion4d.sfm.colmap import MAPPERS, MATCHERS, reconstruct_colmap, result_from_reconstruction
from motion4d.sfm.evaluate import (
    PoseErrors,
    align_similarity,
    evaluate_poses,
    pose_auc,
    relative_pose_errors,
)
from motion4d.sfm.export import write_reconstruction
from motion4d.sfm.factor import reconstruct_factorization
from motion4d.sfm.frames import FrameSelection, select_frames, sharpness
from motion4d.sfm.pipeline import (
    CAMERAS,
    ENGINES,
    SfMRun,
    moving_object_masks,
    parse_intrinsics,
    run_sfm,
)

__all__ = [
    "CAMERAS",
    "CAMERA_MODELS",
    "ENGINES",
    "MAPPERS",
    "MATCHERS",
    "FrameSelection",
    "PoseErrors",
    "SfMResult",
    "SfMRun",
    "align_similarity",
    "evaluate_poses",
    "moving_object_masks",
    "parse_intrinsics",
    "pose_auc",
    "reconstruct_colmap",
    "reconstruct_factorization",
    "relative_pose_errors",
    "result_from_reconstruction",
    "run_sfm",
    "select_frames",
    "sharpness",
    "write_reconstruction",
]
