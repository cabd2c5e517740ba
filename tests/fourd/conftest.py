"""Random Gaussian clouds in front of a camera, for the rasterizer tests."""

from __future__ import annotations

import os

import numpy as np
import pytest

# see motion4d/fourd/__init__.py: passive OpenMP waiting for torch + numba on few cores
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
torch = pytest.importorskip("torch")


def random_gaussians(n, *, width=24, height=20, dtype=None, seed=0, scale=(0.02, 0.12)):
    """N Gaussians in a box seen by a camera at the origin looking down +z."""
    dtype = dtype or torch.float64
    rng = np.random.default_rng(seed)
    means = np.column_stack(
        [rng.uniform(-0.8, 0.8, n), rng.uniform(-0.7, 0.7, n), rng.uniform(1.5, 3.5, n)]
    )
    quats = rng.normal(size=(n, 4))
    scales = np.exp(rng.uniform(np.log(scale[0]), np.log(scale[1]), (n, 3)))
    opac = rng.uniform(0.2, 0.9, n)
    colors = rng.uniform(0, 1, (n, 3))
    f = 0.9 * width
    K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]])
    t = lambda a: torch.tensor(a, dtype=dtype)  # noqa: E731
    return dict(
        means=t(means),
        quats=t(quats),
        scales=t(scales),
        opacities=t(opac),
        colors=t(colors),
        viewmat=t(np.eye(4)),
        K=t(K),
        width=width,
        height=height,
    )


@pytest.fixture
def make_gaussians():
    """The `random_gaussians` factory."""
    return random_gaussians


def render_moving(gaussians, cameras, times, offset):
    """Every camera's view of `gaussians` moved by ``offset(t)`` at each time.

    Returns the `motion4d.fourd.data.SceneData` fields ``images``, ``cameras``,
    ``times``, ``depths`` (infinite off the Gaussians) and ``views``.
    """
    from motion4d.fourd.gaussians import Gaussians

    rest = [gaussians.params[k] for k in ("scales", "quats", "opacities", "sh0", "shN")]
    out = {k: [] for k in ("images", "cameras", "times", "depths", "views")}
    with torch.no_grad():
        for t in times:
            moved = Gaussians(gaussians.params["means"] + offset(t), *rest)
            for v, c in enumerate(cameras):
                r = moved.render(c)
                out["images"].append(r.color.clamp(0, 1).numpy())
                out["depths"].append(np.where(r.alpha.numpy() > 0.5, r.depth.numpy(), np.inf))
                out["cameras"].append(c)
                out["times"].append(t)
                out["views"].append(v)
    return {
        "images": np.stack(out["images"]),
        "cameras": tuple(out["cameras"]),
        "times": np.array(out["times"]),
        "depths": np.stack(out["depths"]),
        "views": np.array(out["views"]),
    }


@pytest.fixture(scope="session")
def moving_views():
    """The `render_moving` function."""
    return render_moving
