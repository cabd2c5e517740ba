"""4D scene models: differentiable Gaussian splatting on the CPU, the model registry.

Needs torch (the ``[4d]`` extra); importing this subpackage without it raises
`ImportError` with the install command.
"""

import os as _os

# torch (libgomp) and the numba kernels (OpenMP layer) run alternately on the same
# few cores; busy-waiting OpenMP workers of one runtime then starve the other (about
# 25x slower steps on 2 cores). Passive waiting fixes it; it only takes effect when
# set before the OpenMP runtimes start, i.e. before torch is first imported.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

try:
    import torch  # noqa: F401
except ImportError as err:  # pragma: no cover - exercised only without torch
    raise ImportError("motion4d.fourd requires torch: pip install 'motion4d[4d]'") from err

from motion4d.fourd.data import SceneData, load_scene, scale_camera
from motion4d.fourd.densify import DensifyStrategy
from motion4d.fourd.dynamic3d import DynamicGaussians
from motion4d.fourd.fitting import (
    FitConfig,
    FitResult,
    fit_static,
    gaussian_param_groups,
    run_fit,
    scene_extent,
)
from motion4d.fourd.gauss4d import Gauss4D, SpaceTimeDensify
from motion4d.fourd.gaussians import PARAM_NAMES, Gaussians
from motion4d.fourd.initialization import (
    INIT_METHODS,
    InitPoints,
    common_view_points,
    initial_points,
    points_from_depth,
    sequence_points,
    triangulate_views,
)
from motion4d.fourd.losses import l1_loss, photometric_loss, ssim
from motion4d.fourd.metrics import covisibility_mask, psnr, ssim_metric
from motion4d.fourd.model import MODELS, Model4D, load_model
from motion4d.fourd.model_io import model_type_of, read_model_file, write_model_file
from motion4d.fourd.projection import (
    Projected,
    RasterConfig,
    covariance_3d,
    eval_sh,
    num_sh_bases,
    project_gaussians,
    quat_to_rotmat,
)
from motion4d.fourd.raster import BACKENDS, RenderOutput, composite, rasterize
from motion4d.fourd.scaffold import MotionScaffold, ScaffoldModel
from motion4d.fourd.static import StaticModel, static_fit_config
from motion4d.fourd.variation_curves import (
    VariationCurves,
    pca_variations,
    variation_curves,
)
from motion4d.fourd.variation_field import GaussianVariationField, GVFConfig, encode_variations

__all__ = [
    "BACKENDS",
    "INIT_METHODS",
    "MODELS",
    "PARAM_NAMES",
    "DensifyStrategy",
    "DynamicGaussians",
    "FitConfig",
    "FitResult",
    "GVFConfig",
    "Gauss4D",
    "GaussianVariationField",
    "Gaussians",
    "InitPoints",
    "Model4D",
    "MotionScaffold",
    "Projected",
    "RasterConfig",
    "RenderOutput",
    "ScaffoldModel",
    "SceneData",
    "SpaceTimeDensify",
    "StaticModel",
    "VariationCurves",
    "common_view_points",
    "composite",
    "covariance_3d",
    "covisibility_mask",
    "encode_variations",
    "eval_sh",
    "fit_static",
    "gaussian_param_groups",
    "initial_points",
    "l1_loss",
    "load_model",
    "load_scene",
    "model_type_of",
    "num_sh_bases",
    "pca_variations",
    "photometric_loss",
    "points_from_depth",
    "project_gaussians",
    "psnr",
    "quat_to_rotmat",
    "rasterize",
    "read_model_file",
    "run_fit",
    "scale_camera",
    "scene_extent",
    "sequence_points",
    "ssim",
    "ssim_metric",
    "static_fit_config",
    "triangulate_views",
    "variation_curves",
    "write_model_file",
]

# the radiance / scene-flow fields (motion4d.fields) register their models here
import motion4d.fields  # noqa: F401
