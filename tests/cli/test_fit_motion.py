import json

import numpy as np
import pytest

from motion4d.cli import geometry as _geometry  # noqa: F401  (registers fit-motion)
from motion4d.cli import run


def make_matches(n=80, outliers=10, seed=0):
    rng = np.random.default_rng(seed)
    h = np.array([[1.02, 0.05, 12.0], [-0.04, 0.98, -7.0], [1e-4, -2e-4, 1.0]])
    src = rng.uniform(0, 400, (n, 2))
    p = np.column_stack([src, np.ones(n)]) @ h.T
    dst = p[:, :2] / p[:, 2:]
    dst[:outliers] = rng.uniform(0, 400, (outliers, 2))
    return h, src, dst


def fit(capsys, args):
    code = run(["fit-motion", *args])
    out = capsys.readouterr()
    return code, out


def test_npz_homography(tmp_path, capsys):
    h, src, dst = make_matches()
    path = tmp_path / "m.npz"
    np.savez(path, src=src, dst=dst)
    code, out = fit(capsys, [str(path), "--model", "homography", "--threshold", "1", "--seed", "3"])
    assert code == 0, out.err
    res = json.loads(out.out)
    assert res["model"] == "homography"
    np.testing.assert_allclose(np.array(res["matrix"]), h, atol=1e-8)
    assert res["inliers"] == list(range(10, 80))
    assert res["rmse"] < 1e-8


def test_csv_affine_with_header_and_modes(tmp_path, capsys):
    rng = np.random.default_rng(1)
    src = rng.uniform(0, 100, (20, 2))
    dst = src @ np.array([[1.1, 0.1], [-0.2, 0.9]]).T + [3.0, 4.0]
    path = tmp_path / "m.csv"
    rows = "\n".join(",".join(f"{v:.17g}" for v in r) for r in np.hstack([src, dst]))
    path.write_text("x0,y0,x1,y1\n" + rows + "\n")
    for robust in ("none", "ransac", "lo-ransac"):
        code, out = fit(capsys, [str(path), "--model", "affine", "--robust", robust])
        assert code == 0, out.err
        res = json.loads(out.out)
        np.testing.assert_allclose(res["matrix"][0], [1.1, 0.1, 3.0], atol=1e-9)
        assert len(res["inliers"]) == 20


@pytest.mark.parametrize(
    "args,match",
    [
        (["--model", "projective"], "unknown motion model"),
        (["--robust", "magsac"], "--robust"),
        (["--threshold", "-1"], "threshold"),
    ],
)
def test_bad_options(tmp_path, capsys, args, match):
    _, src, dst = make_matches()
    path = tmp_path / "m.npz"
    np.savez(path, src=src, dst=dst)
    code, out = fit(capsys, [str(path), *args])
    assert code == 2
    assert match in out.err
    assert len(out.err.strip().splitlines()) == 1


def test_bad_files(tmp_path, capsys):
    code, out = fit(capsys, [str(tmp_path / "missing.npz")])
    assert code == 2 and "not found" in out.err
    p = tmp_path / "m.npz"
    np.savez(p, a=np.zeros((3, 2)))
    code, out = fit(capsys, [str(p)])
    assert code == 2 and "'src' and 'dst'" in out.err
    np.savez(p, src=np.zeros((5, 2)), dst=np.zeros((4, 2)))
    code, out = fit(capsys, [str(p)])
    assert code == 2 and "dst must have as many points" in out.err
    np.savez(p, src=np.full((5, 2), np.nan), dst=np.zeros((5, 2)))
    code, out = fit(capsys, [str(p)])
    assert code == 2 and "NaN" in out.err
    np.savez(p, src=np.zeros((2, 2)), dst=np.zeros((2, 2)))
    code, out = fit(capsys, [str(p), "--model", "homography"])
    assert code == 2 and "at least 4" in out.err
    c = tmp_path / "m.csv"
    c.write_text("1,2,3\n")
    code, out = fit(capsys, [str(c)])
    assert code == 2 and "4 values" in out.err
    t = tmp_path / "m.txt"
    t.write_text("")
    code, out = fit(capsys, [str(t)])
    assert code == 2 and ".npz or .csv" in out.err


def test_degenerate_and_all_outliers(tmp_path, capsys):
    p = tmp_path / "m.npz"
    t = np.linspace(0, 10, 12)
    line = np.column_stack([t, t])
    np.savez(p, src=line, dst=line + 1.0)
    code, out = fit(capsys, [str(p), "--model", "affine", "--robust", "none"])
    assert code == 2 and "collinear" in out.err
    rng = np.random.default_rng(5)
    np.savez(p, src=rng.uniform(0, 500, (100, 2)), dst=rng.uniform(0, 500, (100, 2)))
    code, out = fit(capsys, [str(p), "--model", "homography", "--threshold", "0.5"])
    assert code == 2 and "inliers" in out.err
