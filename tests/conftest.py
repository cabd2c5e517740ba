"""Shared fixtures: the read-only benchmark data beside the repository, a fitted 4D model."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of ../shared/data; skips the test when it is absent."""
    if not DATA.is_dir():
        pytest.skip("../shared/data is not available")
    return DATA.resolve()


@pytest.fixture(scope="session")
def middlebury(shared_data: Path) -> Path:
    path = shared_data / "middlebury"
    if not (path / "RubberWhale" / "flow10.flo").is_file():
        pytest.skip("Middlebury data not available")
    return path


@pytest.fixture
def fit_render_4d(tmp_path: Path) -> Callable[[str, int], tuple[Path, Path]]:
    """Fit ``fit4d --model M --iters N`` to a 2-view, 2-time 16 px rigid scene, then render it.

    Calling the fixture with (model, iters) runs ``synth-scene``, ``fit4d`` and ``render4d``
    at the test cameras through the CLI, checks the trajectories (two times, some finite
    points) and that every test view was rendered, and returns (model folder,
    transforms_test.json). Used by the CLI tests of the Gaussian and the field models.
    """
    from motion4d.cli import run

    def fit(model: str, iters: int) -> tuple[Path, Path]:
        root = tmp_path / "dyn"
        args = ["synth-scene", "-o", str(root), "--scene", "rigid", "--views", "2"]
        assert run([*args, "--frames", "2", "--size", "16"]) == 0
        out = tmp_path / "model"
        fit_args = ["fit4d", str(root), "-o", str(out), "--model", model]
        assert run([*fit_args, "--iters", str(iters)]) == 0
        traj = np.load(out / "trajectories.npz")
        assert traj["means"].shape[0] == len(traj["times"]) == 2
        assert traj["means"].shape[1] > 0 and np.isfinite(traj["means"]).all()
        renders = tmp_path / "renders"
        test = root / "transforms_test.json"
        assert run(["render4d", str(out), "--transforms", str(test), "-o", str(renders)]) == 0
        frames = json.loads(test.read_text())["frames"]
        assert all((renders / (fr["file_path"][2:] + ".png")).is_file() for fr in frames)
        return out, test

    return fit
