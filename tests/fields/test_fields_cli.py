"""fit4d / render4d / export4d with the field models."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from motion4d.cli import run


@pytest.mark.parametrize("model", ["kplanes", "nsff"])
def test_fit_render_export(model, tmp_path, fit_render_4d):
    out, test = fit_render_4d(model, 3)
    at = tmp_path / "at"
    code = run(["render4d", str(out), "--transforms", str(test), "-o", str(at), "--time", "0.37"])
    assert code == 0
    npz = tmp_path / "p.npz"
    assert run(["export4d", str(out), "-o", str(npz), "--num-times", "3"]) == 0
    assert np.load(npz)["means"].shape[0] == 3
    bad = tmp_path / "bad"
    code = run(["render4d", str(out), "--transforms", str(test), "-o", str(bad), "--time", "2"])
    assert code == 2 and not bad.exists()
