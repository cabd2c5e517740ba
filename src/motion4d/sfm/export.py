"""Write a reconstruction: COLMAP text model, points.ply, transforms.json; all or nothing.

The output folder holds

- ``sparse/0/{cameras,images,points3D}.txt``: the COLMAP text model [1]_;
- ``points.ply``: the sparse points with their colours (`motion4d.io.ply`);
- ``images/``: the images the cameras refer to (a video's keyframes);
- ``transforms.json``: nerfstudio / D-NeRF cameras [2]_ of the registered images
  (camera-to-world, OpenGL axes, `motion4d.io.scene`) with a per-frame ``time``
  for a video and ``ply_file_path`` naming the sparse points, which
  ``motion4d fit4d`` reads to initialise its Gaussians.

Everything is written in a temporary folder beside the target and renamed at the
end. A factorization result (orthographic cameras) writes ``points.ply`` and
``factorization.npz`` (motion matrix, translation, shape) only.

References
----------
.. [1] colmap.github.io/format.html (text model format).
.. [2] M. Tancik et al., "Nerfstudio: A Modular Framework for Neural Radiance Field
   Development", SIGGRAPH 2023 (``transforms.json``, ``ply_file_path``).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from motion4d.io.atomic import atomic_dir
from motion4d.io.ply import write_point_ply
from motion4d.io.scene import write_transforms
from motion4d.sfm._common import SfMResult

__all__ = ["write_reconstruction"]


def write_reconstruction(
    path: str | os.PathLike[str],
    result: SfMResult,
    image_dir: str | os.PathLike[str],
    *,
    times: Mapping[str, float] | None = None,
    image_names: Sequence[str] | None = None,
) -> Path:
    """Write `result` to the folder `path` (new or empty), atomically.

    Parameters
    ----------
    path : path-like
    result : SfMResult
        Must be truthy (something registered).
    image_dir : path-like
        Where the result's images are; they are copied to ``path/images``.
    times : mapping of str to float, optional
        Normalised time of each image (a video); 0 for every image otherwise.
    image_names : sequence of str, optional
        Images to copy (default: the result's).

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        If `result` is falsy (nothing is written) or `path` exists and is not empty.
    """
    if not result:
        raise ValueError(result.message or "nothing registered: no output written")
    with atomic_dir(path) as tmp:
        (tmp / "images").mkdir()
        for name in image_names or result.image_names:
            if (Path(image_dir) / name).is_file():  # track files have no images
                shutil.copy2(Path(image_dir) / name, tmp / "images" / name)
        write_point_ply(tmp / "points.ply", result.points, result.colors)
        if result.engine == "factorization":
            fac = result.model
            np.savez(
                tmp / "factorization.npz",
                motion=fac.motion,
                shape=fac.shape,
                translation=fac.translation,
                image_names=np.array(result.image_names),
                metric=fac.metric,
            )
        else:
            model_dir = tmp / "sparse" / "0"
            model_dir.mkdir(parents=True)
            result.model.write_text(model_dir)
            times = times or {}
            order = [n for n in result.image_names if n in result.cameras]
            frames = [
                {
                    "file_path": f"images/{n}",
                    "camera": result.cameras[n],
                    "time": float(times.get(n, 0.0)),
                }
                for n in order
            ]
            write_transforms(
                tmp / "transforms.json",
                frames,
                result.cameras[order[0]],
                ply_file_path="points.ply",
                engine=result.engine,
            )
    return Path(path)
