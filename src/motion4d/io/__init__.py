"""Input and output: images, videos, flow files, trajectories, 4D scenes, Gaussian PLY.

Video, image and flow I/O import OpenCV / PyAV only when called; nothing here imports torch.
"""

from motion4d.io.atomic import atomic_path, check_output_path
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
    read_hopkins,
    read_trajectories,
)
from motion4d.io.image import fit_size, read_image, resize_images, write_image
from motion4d.io.panoptic import read_panoptic, read_panoptic_points
from motion4d.io.ply import GaussianPly, read_gaussian_ply, read_ply_vertices, write_gaussian_ply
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
from motion4d.io.video import VideoReader, VideoWriter, read_frames

__all__ = [
    "GaussianPly",
    "HopkinsSequence",
    "SceneFrame",
    "SceneSplit",
    "VideoReader",
    "VideoWriter",
    "atomic_path",
    "check_output_path",
    "find_trajectory_files",
    "find_transforms",
    "fit_size",
    "load_split_images",
    "read_flo",
    "read_flow",
    "read_frames",
    "read_gaussian_ply",
    "read_hopkins",
    "read_image",
    "read_kitti_flow",
    "read_panoptic",
    "read_panoptic_points",
    "read_ply_vertices",
    "read_rgba",
    "read_scene_points",
    "read_trajectories",
    "read_transforms",
    "resize_images",
    "write_flo",
    "write_flow",
    "write_gaussian_ply",
    "write_image",
    "write_kitti_flow",
    "write_transforms",
]
