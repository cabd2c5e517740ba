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

__all__ = [
    "CAMERA_MODELS",
    "MAPPERS",
    "MATCHERS",
    "PoseErrors",
    "SfMResult",
    "align_similarity",
    "evaluate_poses",
    "pose_auc",
    "reconstruct_colmap",
    "relative_pose_errors",
    "result_from_reconstruction",
]
