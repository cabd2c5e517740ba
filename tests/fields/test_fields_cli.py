"""fit4d / render4d / export4d with the field models."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("torch")

from motion4d.cli import run


@pytest.mark.parametrize("model", ["kplanes", "nsff"])
def test_fit_render_export(model, tmp_path):
    root = tmp_path / "dyn"
    args = ["synth-scene", "-o", str(root), "--scene", "rigid", "--views", "2"]
    assert run([*args, "--frames", "2", "--size", "16"]) == 0
    out = tmp_path / "model"
    assert run(["fit4d", str(root), "-o", str(out), "--model", model, "--iters", "3"]) == 0
    traj = np.load(out / "trajectories.npz")
    assert traj["means"].shape[0] == len(traj["times"]) == 2
    assert traj["means"].shape[1] > 0 and np.isfinite(traj["means"]).all()
    renders = tmp_path / "renders"
    test = root / "transforms_test.json"
    assert run(["render4d", str(out), "--transforms", str(test), "-o", str(renders)]) == 0
    frames = json.loads(test.read_text())["frames"]
    assert all((renders / (fr["file_path"][2:] + ".png")).is_file() for fr in frames)
    at = tmp_path / "at"
    code = run(["render4d", str(out), "--transforms", str(test), "-o", str(at), "--time", "0.37"])
    assert code == 0
    npz = tmp_path / "p.npz"
    assert run(["export4d", str(out), "-o", str(npz), "--num-times", "3"]) == 0
    assert np.load(npz)["means"].shape[0] == 3
    bad = tmp_path / "bad"
    code = run(["render4d", str(out), "--transforms", str(test), "-o", str(bad), "--time", "2"])
    assert code == 2 and not bad.exists()
