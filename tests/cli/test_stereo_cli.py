import json

import numpy as np

from motion4d.cli import run
from motion4d.io import read_pfm, write_image, write_pfm


def make_pair(tmp_path, shift=3):
    rng = np.random.default_rng(0)
    right = rng.uniform(0, 1, (30, 60)).astype(np.float32)
    left = np.roll(right, shift, axis=1)
    write_image(tmp_path / "l.png", left)
    write_image(tmp_path / "r.png", right)
    return tmp_path / "l.png", tmp_path / "r.png"


def test_stereo_and_eval(tmp_path, capsys):
    left, right = make_pair(tmp_path)
    out = tmp_path / "d.pfm"
    for method in ("sgm", "bm"):
        assert (
            run(
                [
                    "stereo",
                    str(left),
                    str(right),
                    "-o",
                    str(out),
                    "-m",
                    method,
                    "--max-disparity",
                    "8",
                ]
            )
            == 0
        )
        d = read_pfm(out)
        assert d.shape == (30, 60)
        assert abs(np.nanmedian(d[:, 10:]) - 3.0) < 0.05
    gt = np.full((30, 60), 3.0, np.float32)
    write_pfm(tmp_path / "gt.pfm", gt)
    capsys.readouterr()
    assert run(["eval-disparity", str(out), str(tmp_path / "gt.pfm"), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res) == {"all", "nonocc"}
    assert res["nonocc"]["bad_1"] < 10.0
    assert res["nonocc"]["num_pixels"] < res["all"]["num_pixels"]  # the left border is occluded


def test_stereo_bad_input(tmp_path, capsys):
    left, right = make_pair(tmp_path)
    other = tmp_path / "o.png"
    write_image(other, np.zeros((31, 60), np.float32))
    out = tmp_path / "d.pfm"
    assert run(["stereo", str(left), str(other), "-o", str(out)]) == 2
    assert "differ in size" in capsys.readouterr().err
    assert run(["stereo", str(left), str(right), "-o", str(out), "--max-disparity", "61"]) == 2
    assert "image width" in capsys.readouterr().err
    assert run(["stereo", str(left), str(right), "-o", str(out), "-m", "sgn"]) == 2
    assert "did you mean 'sgm'" in capsys.readouterr().err
    assert not out.exists()
    assert run(["stereo", "--list-methods"]) == 0
    assert capsys.readouterr().out.split()[0] == "sgm"


def test_eval_disparity_bad_input(tmp_path, capsys):
    write_pfm(tmp_path / "a.pfm", np.ones((4, 5), np.float32))
    write_pfm(tmp_path / "b.pfm", np.ones((5, 5), np.float32))
    assert run(["eval-disparity", str(tmp_path / "a.pfm"), str(tmp_path / "b.pfm")]) == 2
    (tmp_path / "c.pfm").write_bytes(b"junk")
    assert run(["eval-disparity", str(tmp_path / "c.pfm"), str(tmp_path / "b.pfm")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "not a PFM" in err
