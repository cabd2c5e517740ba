"""Video -> sfm -> fit4d -> render4d on a small synthetic dynamic scene."""

import json

import pytest

pytest.importorskip("pycolmap")
pytest.importorskip("torch")

from motion4d.cli import run
from motion4d.io.image import read_image, write_image
from motion4d.io.poses import read_poses
from motion4d.sfm import evaluate_poses
from motion4d.synth.dynamic_scene import make_dynamic_scene


@pytest.mark.slow
def test_video_to_sfm_to_fit4d_to_render4d(tmp_path, capsys):
    scene = make_dynamic_scene("sfm", views=1, frames=14, size=128, test_views=0, samples=1)
    frames = tmp_path / "video"
    frames.mkdir()
    for i, view in enumerate(scene.train):
        write_image(frames / f"f{i:03d}.png", view.image)
    k = scene.train[0].camera.K
    out = tmp_path / "sfm"
    intr = f"{k[0, 0]},{k[1, 1]},{k[0, 2]},{k[1, 2]}"
    assert run(["sfm", str(frames / "*.png"), "-o", str(out), "--intrinsics", intr]) == 0
    assert "registered" in capsys.readouterr().out
    for name in ("cameras.txt", "images.txt", "points3D.txt"):
        assert (out / "sparse" / "0" / name).is_file()
    meta = json.loads((out / "transforms.json").read_text())
    assert meta["ply_file_path"] == "points.ply"
    times = [f["time"] for f in meta["frames"]]
    assert times == sorted(times) and 0.0 <= times[0] < times[-1] <= 1.0
    gt = {f"frame_{i:05d}.png": v.camera for i, v in enumerate(scene.train)}
    pred = read_poses(out / "transforms.json")
    assert read_poses(out).keys() == pred.keys()
    err = evaluate_poses(pred, {n: gt[n] for n in pred})
    assert err.num_registered >= 8
    assert err.median_rotation_error < 1.0
    model = tmp_path / "model"
    assert run(["fit4d", str(out), "-o", str(model), "--iters", "20"]) == 0
    assert (
        run(
            [
                "render4d",
                str(model),
                "--transforms",
                str(out / "transforms.json"),
                "-o",
                str(tmp_path / "render"),
            ]
        )
        == 0
    )
    rendered = sorted((tmp_path / "render" / "images").glob("*.png"))
    assert len(rendered) == len(pred)
    assert read_image(rendered[0]).shape[:2] == (128, 128)
