import json

import numpy as np
import pytest

pytest.importorskip("pycolmap")

from motion4d.cli import run
from motion4d.io.image import write_image


def noise_images(folder, sizes, seed=0):
    folder.mkdir()
    rng = np.random.default_rng(seed)
    for i, (h, w) in enumerate(sizes):
        write_image(folder / f"im{i}.png", rng.uniform(0, 1, (h, w, 3)).astype(np.float32))
    return folder


def test_fewer_than_two_images(tmp_path, capsys):
    src = noise_images(tmp_path / "one", [(40, 50)])
    assert run(["sfm", str(src), "-o", str(tmp_path / "out")]) == 2
    assert "at least 2 images" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_images_of_different_sizes(tmp_path, capsys):
    src = noise_images(tmp_path / "mixed", [(40, 50), (40, 60)])
    assert run(["sfm", str(src), "-o", str(tmp_path / "out")]) == 2
    assert "share one size" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_unknown_camera_model_and_options(tmp_path, capsys):
    src = noise_images(tmp_path / "two", [(40, 50), (40, 50)])
    assert run(["sfm", str(src), "-o", str(tmp_path / "o"), "--camera-model", "FISHEYE9"]) == 2
    assert "camera model" in capsys.readouterr().err
    assert run(["sfm", str(src), "-o", str(tmp_path / "o"), "--camera", "weird"]) == 2
    assert run(["sfm", str(src), "-o", str(tmp_path / "o"), "--camera", "affine"]) == 2
    assert run(["sfm", str(src), "-o", str(tmp_path / "o"), "--intrinsics", "1,2,x"]) == 2
    assert run(["sfm", str(src), "-o", str(tmp_path / "o"), "--mask-moving"]) == 2
    assert not (tmp_path / "o").exists()


def test_video_too_short(tmp_path, capsys):
    src = noise_images(tmp_path / "frames", [(40, 50), (40, 50)])
    assert run(["sfm", str(src / "*.png"), "-o", str(tmp_path / "out")]) == 2
    assert "too short" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_nothing_registers(tmp_path, capsys):
    # unrelated noise images: no two-view geometry, nothing can register
    src = noise_images(tmp_path / "noise", [(64, 64)] * 3, seed=3)
    assert run(["sfm", str(src), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "nothing written" in err
    assert not (tmp_path / "out").exists()


def test_eval_poses_cli(tmp_path, capsys):
    from motion4d.geometry.camera import look_at
    from motion4d.io.scene import write_transforms
    from motion4d.types import Camera

    k = np.array([[50.0, 0, 32], [0, 50.0, 32], [0, 0, 1]])
    frames = []
    for i in range(4):
        pose = look_at(np.array([3 * np.cos(i), 3 * np.sin(i), 1.0]), np.zeros(3))
        frames.append({"file_path": f"images/{i}.png", "camera": Camera(k, pose.R, pose.t, 64, 64)})
    write_transforms(tmp_path / "a.json", frames, frames[0]["camera"])
    assert run(["eval-poses", str(tmp_path / "a.json"), str(tmp_path / "a.json"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["auc@1"] == pytest.approx(100.0) and out["ate"] < 1e-9
    assert run(["eval-poses", str(tmp_path / "a.json"), str(tmp_path / "nope")]) == 2
