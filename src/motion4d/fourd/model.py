"""The interface every 4D model implements, and the registry `fit4d` / `render4d` use.

A 4D model is fitted to a `motion4d.fourd.data.SceneData` (posed images with times),
renders any camera at any time ``t`` in [0, 1], gives the world positions of its
Gaussians at a time (its motion, exported as particles), and saves to / loads from
one model file tagged with its type (`motion4d.fourd.model_io`).

How a new model plugs in
------------------------
1. Subclass `Model4D` in a module of `motion4d.fourd` named after the model, set
   `Model4D.model_type` to its registry name and implement the abstract methods:

   * ``fit(cls, scene, *, iters, seed, callback, **options) -> Model`` (a
     classmethod; reuse `motion4d.fourd.fitting.run_fit`,
     `motion4d.fourd.densify.DensifyStrategy` and
     `motion4d.fourd.initialization.initial_points`; report progress through
     ``callback(step, {"loss", "psnr", "num"})``);
   * ``gaussians_at(t) -> Gaussians`` (the 3D Gaussians at time t; `render`,
     `means_at`, `trajectories` and the per-time PLY files derive from it unless
     overridden);
   * ``to_arrays() -> dict`` and ``from_arrays(cls, arrays, meta) -> Model``
     (classmethod): the model's tensors as numpy arrays, Gaussian sets in gsplat's
     layout (`motion4d.fourd.Gaussians.arrays`, optionally prefixed).

   `save` / `load` (atomic, type-tagged, NaN-checked), `render`, `means_at`,
   `trajectories` and `check_time` come from the base class; ``self.meta`` (a JSON-able dict with at
   least ``background``, ``width``, ``height`` and ``times``) is saved with the model.
2. Register it at the end of its module::

       MODELS.register("mymodel", MyModel, summary="one line for --list-models")

3. Import the module in ``motion4d/fourd/__init__.py``. `fit4d --model mymodel`,
   `render4d` and `export4d` then work without further changes: they dispatch on
   `MODELS` and on the type tag of the model file.
"""

from __future__ import annotations

import abc
import math
import os
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from torch import Tensor

from motion4d._registry import Registry
from motion4d.fourd.gaussians import Gaussians
from motion4d.fourd.model_io import model_type_of, read_model_file, write_model_file
from motion4d.fourd.raster import RenderOutput
from motion4d.types import Camera

__all__ = ["MODELS", "Model4D", "load_model"]

#: The registry of 4D model types: name -> `Model4D` subclass.
MODELS: Registry = Registry("4D model")


class Model4D(abc.ABC):
    """Base class of the 4D models (see the module docstring for how to add one).

    Attributes
    ----------
    model_type : str
        Registry name, written into model files.
    min_times : int
        Fewest distinct training times (dynamic models: 2); see `check_scene`.
    time_varying : bool
        False for the static model: ``fit4d`` then writes one PLY for all times.
    meta : dict
        JSON-able facts saved with the model: ``background`` (3 floats), ``width``,
        ``height``, ``times`` (the training times), the scene and the fit settings.
    """

    model_type: ClassVar[str] = ""
    #: Fewest distinct training times the model can be fitted to.
    min_times: ClassVar[int] = 1
    #: Whether the Gaussians change with time (False: one PLY stands for every time).
    time_varying: ClassVar[bool] = True
    meta: dict[str, Any]

    @classmethod
    def check_scene(cls, scene: Any) -> None:
        """ValueError (one line) when `scene` cannot be fitted by this model."""
        n = len(scene.unique_times)
        if n < cls.min_times:
            raise ValueError(
                f"the {cls.model_type!r} model needs a scene with at least {cls.min_times} "
                f"distinct times; got {n}"
            )

    @classmethod
    @abc.abstractmethod
    def fit(
        cls,
        scene: Any,
        *,
        iters: int = 2000,
        seed: int = 0,
        callback: Any = None,
        **options: Any,
    ) -> Model4D:
        """Fit a model to a `motion4d.fourd.data.SceneData`."""

    def render(
        self, camera: Camera, t: float = 0.0, *, background: Tensor | None = None
    ) -> RenderOutput:
        """Render `camera` at time `t` in [0, 1] (the model's background by default).

        The Gaussians of `gaussians_at` rasterized; a model with its own rendering path
        (e.g. one that keeps gradients through the time slice) overrides it.
        """
        bg = self.background_tensor() if background is None else background
        return self.gaussians_at(t).render(camera, background=bg)

    @abc.abstractmethod
    def gaussians_at(self, t: float) -> Gaussians:
        """The model's 3D Gaussians at time `t` (detached)."""

    @abc.abstractmethod
    def to_arrays(self) -> dict[str, np.ndarray]:
        """The model's state as named numpy arrays (for `save`)."""

    @classmethod
    @abc.abstractmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> Model4D:
        """Rebuild a model from `to_arrays` output and its meta."""

    # -- shared behaviour ------------------------------------------------------------

    @staticmethod
    def check_time(t: float) -> float:
        """`t` as a float, or ValueError unless it is a finite time in [0, 1]."""
        try:
            v = float(t)
        except (TypeError, ValueError):
            raise ValueError(f"time must be a number in [0, 1]; got {t!r}") from None
        if not math.isfinite(v) or not 0.0 <= v <= 1.0:
            raise ValueError(f"time must be in [0, 1]; got {t!r}")
        return v

    @property
    def times(self) -> np.ndarray:
        """The training times, shape (T,) (``[0]`` when the model does not say)."""
        return np.asarray(self.meta.get("times", [0.0]), dtype=np.float64)

    def background_tensor(self) -> Tensor:
        """The model's background colour as a (3,) float32 tensor."""
        import torch

        return torch.tensor(self.meta.get("background", [0.0, 0.0, 0.0]), dtype=torch.float32)

    def means_at(self, t: float) -> np.ndarray:
        """World positions of the Gaussians at time `t`, shape (N, 3), float32."""
        return self.gaussians_at(self.check_time(t)).params["means"].detach().numpy()

    def trajectories(self, times: Sequence[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The motion as particles: ``means`` (T, N, 3) at `times` (the training times)."""
        ts = self.times if times is None else np.asarray(times, dtype=np.float64)
        return np.stack([self.means_at(float(t)) for t in ts]), ts

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model file atomically, tagged with `model_type`."""
        write_model_file(path, self.model_type, self.to_arrays(), self.meta)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Model4D:
        """Read a model file of this type (ValueError for another type, NaN, corruption)."""
        _, arrays, meta = read_model_file(path, expected=cls.model_type)
        return cls.from_arrays(arrays, meta)


def load_model(path: str | os.PathLike[str], model_type: str | None = None) -> Model4D:
    """Load any registered model from its file (or ``DIR/model.npz``).

    Parameters
    ----------
    path : path-like
    model_type : str, optional
        Required type; a file of another type raises ValueError.

    Raises
    ------
    ValueError
        Unknown or unexpected model type, corrupt file, NaN in the model.
    """
    kind = model_type_of(path)
    if model_type is not None:
        MODELS.get(model_type)
        if kind != model_type:
            raise ValueError(f"{str(path)!r} holds a {kind!r} model; expected {model_type!r}")
    cls = MODELS.get(kind).function
    return cls.load(path)
