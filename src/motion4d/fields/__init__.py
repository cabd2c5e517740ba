"""Space-time radiance fields and neural scene flow fields on factorised feature planes.

Needs torch (the ``[4d]`` extra). Importing registers the ``kplanes`` and ``nsff``
models in `motion4d.fourd.model.MODELS`.
"""

from motion4d.fields._common import FieldConfig, FieldModel, scene_box
from motion4d.fields.kplanes import KPlanes
from motion4d.fields.nsff import NSFF
from motion4d.fields.planes import FeaturePlanes, PlaneField, plane_tv, time_smoothness
from motion4d.fields.rendering import (
    OccupancyGrid,
    RaySamples,
    SceneBox,
    camera_rays,
    composite,
    sample_ray,
)

__all__ = [
    "NSFF",
    "FeaturePlanes",
    "FieldConfig",
    "FieldModel",
    "KPlanes",
    "OccupancyGrid",
    "PlaneField",
    "RaySamples",
    "SceneBox",
    "camera_rays",
    "composite",
    "plane_tv",
    "sample_ray",
    "scene_box",
    "time_smoothness",
]
