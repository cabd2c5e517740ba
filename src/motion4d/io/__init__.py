"""Input and output: images, videos, flow files, trajectories, 4D scenes, PLY, camera sets.

Video, image and flow I/O import OpenCV / PyAV only when called; nothing here imports torch.
"""

from motion4d.io.atomic import atomic_path, check_output_path
from motion4d.io.disparity import read_disparity, read_pfm, write_pfm
from motion4d.io.flo import (
    read_flo,
    read_flow,
    read_kitti_flow,
    write_flo,
    write_flow,
    write_kitti_flow,
)
from motion4d.io.hopkins import (
    HopkinsSequence,
    find_trajectory_files,
    from_hopkins,
    load_hopkins,
    read_hopkins,
    read_trajectories,
    save_hopkins,
    to_hopkins,
)
from motion4d.io.image import fit_size, read_image, resize_images, write_image
from motion4d.io.labels import (
    MAX_LABEL_LAYERS,
    UNLABELLED_CODE,
    decode_label_map,
    encode_label_map,
    read_label_map,
    write_label_map,
)
from motion4d.io.panoptic import read_panoptic, read_panoptic_points
from motion4d.io.ply import (
    GaussianPly,
    read_gaussian_ply,
    read_ply_vertices,
    read_point_ply,
    write_gaussian_ply,
    write_point_ply,
)
from motion4d.io.poses import (
    read_colmap_cameras,
    read_middlebury_cameras,
    read_poses,
    read_strecha_cameras,
)
from motion4d.io.scene import (
    SceneFrame,
    SceneSplit,
    find_transforms,
    load_split_images,
    read_rgba,
    read_scene_points,
    read_transforms,
    write_transforms,
)
from motion4d.io.tracks import complete_tracks, load_tracks, save_tracks
from motion4d.io.video import VideoReader, VideoWriter, read_frames

__all__ = [
    "MAX_LABEL_LAYERS",
    "UNLABELLED_CODE",
    "GaussianPly",
    "HopkinsSequence",
    "SceneFrame",
    "SceneSplit",
    "VideoReader",
    "VideoWriter",
    "atomic_path",
    "check_output_path",
    "complete_tracks",
    "decode_label_map",
    "encode_label_map",
    "find_trajectory_files",
    "find_transforms",
    "fit_size",
    "from_hopkins",
    "load_hopkins",
    "load_split_images",
    "load_tracks",
    "read_colmap_cameras",
    "read_disparity",
    "read_flo",
    "read_flow",
    "read_frames",
    "read_gaussian_ply",
    "read_hopkins",
    "read_image",
    "read_kitti_flow",
    "read_label_map",
    "read_middlebury_cameras",
    "read_panoptic",
    "read_panoptic_points",
    "read_pfm",
    "read_ply_vertices",
    "read_point_ply",
    "read_poses",
    "read_rgba",
    "read_scene_points",
    "read_strecha_cameras",
    "read_trajectories",
    "read_transforms",
    "resize_images",
    "save_hopkins",
    "save_tracks",
    "to_hopkins",
    "write_flo",
    "write_flow",
    "write_gaussian_ply",
    "write_image",
    "write_kitti_flow",
    "write_label_map",
    "write_pfm",
    "write_point_ply",
    "write_transforms",
]
