import json

import numpy as np
import pytest

pytest.importorskip("torch")

from motion4d.cli import run


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli") / "scene"
    assert (
        run(
            [
                "synth-scene",
                "-o",
                str(root),
                "--scene",
                "static",
                "--views",
                "3",
                "--frames",
                "1",
                "--size",
                "16",
            ]
        )
        == 0
    )
    return root


def test_list_scenes(capsys):
    assert run(["synth-scene", "--list-scenes"]) == 0
    out = capsys.readouterr().out
    assert "articulated" in out and "deforming" in out


def test_synth_fit_render(scene, tmp_path, capsys):
    assert (scene / "transforms_train.json").is_file()
    out = tmp_path / "model"
    assert run(["fit4d", str(scene), "-o", str(out), "--model", "static", "--iters", "15"]) == 0
    assert (out / "ply" / "t0000.ply").is_file() and (out / "model.npz").is_file()
    traj = np.load(out / "trajectories.npz")
    assert traj["means"].ndim == 3 and traj["means"].shape[0] == len(traj["times"]) == 1
    renders = tmp_path / "renders"
    code = run(
        [
            "render4d",
            str(out),
            "--transforms",
            str(scene / "transforms_test.json"),
            "-o",
            str(renders),
        ]
    )
    assert code == 0
    frames = json.loads((scene / "transforms_test.json").read_text())["frames"]
    for fr in frames:
        assert (renders / (fr["file_path"][2:] + ".png")).is_file()


def test_errors_one_line_exit_2(scene, tmp_path, capsys):
    assert run(["fit4d", str(scene), "-o", str(tmp_path / "o"), "--model", "gauss5d"]) == 2
    assert "--model" in capsys.readouterr().err
    # a registered dynamic model on a scene of one time: one line, exit 2, no output
    assert run(["fit4d", str(scene), "-o", str(tmp_path / "o"), "--model", "gauss4d"]) == 2
    assert "at least 2" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    assert run(["synth-scene", "-o", str(scene)]) == 2
    assert "not empty" in capsys.readouterr().err
    other = tmp_path / "other.npz"
    np.savez(other, model_type=np.array("dynamic"))
    assert (
        run(
            [
                "render4d",
                str(other),
                "--transforms",
                str(scene / "transforms_test.json"),
                "-o",
                str(tmp_path / "r"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "dynamic" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()
    bad = tmp_path / "bad"
    bad.mkdir()
    data = json.loads((scene / "transforms_train.json").read_text())
    data["frames"][0]["time"] = 2.0
    (bad / "transforms_train.json").write_text(json.dumps(data))
    assert run(["fit4d", str(bad), "-o", str(tmp_path / "o2")]) == 2
    assert "time" in capsys.readouterr().err
    assert not (tmp_path / "o2").exists()


@pytest.mark.parametrize("model", ["dynamic3d", "gauss4d"])
def test_dynamic_models_fit_render_export(model, tmp_path, fit_render_4d):
    out, _ = fit_render_4d(model, 12)
    seq = tmp_path / "seq"
    code = run(
        ["export4d", str(out), "-o", str(seq), "--format", "ply-sequence", "--num-times", "3"]
    )
    assert code == 0 and len(list(seq.glob("*.ply"))) == 3


@pytest.fixture(scope="module")
def fitted(scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("fit") / "model"
    assert run(["fit4d", str(scene), "-o", str(out), "--iters", "5", "--max-size", "12"]) == 0
    return out


def test_export4d_and_render_any_time(fitted, scene, tmp_path):
    from motion4d.fourd import load_model
    from motion4d.io.image import read_image
    from motion4d.io.ply import read_gaussian_ply

    model = load_model(fitted)
    assert model.model_type == "static" and model.meta["width"] == 12
    assert run(["export4d", str(fitted), "-o", str(tmp_path / "m.npz"), "--format", "npz"]) == 0
    z = np.load(tmp_path / "m.npz")
    np.testing.assert_allclose(z["means"][0], model.means_at(0.0))
    seq = tmp_path / "seq"
    code = run(
        ["export4d", str(fitted), "-o", str(seq), "--format", "ply-sequence", "--num-times", "3"]
    )
    assert code == 0 and len(list(seq.glob("*.ply"))) == 3
    assert read_gaussian_ply(seq / "t0002.ply").num_gaussians == len(model.gaussians)
    test = str(scene / "transforms_test.json")
    out = tmp_path / "r"
    args = ["render4d", str(fitted), "--transforms", test, "-o", str(out), "--time", "0.5"]
    assert run([*args, "--max-size", "12", "--model", "static"]) == 0
    first = json.loads((scene / "transforms_test.json").read_text())["frames"][0]["file_path"]
    assert read_image(out / (first[2:] + ".png")).shape == (12, 12, 3)


def test_bad_input_one_line_exit_2_nothing_written(fitted, scene, tmp_path, capsys):
    from motion4d.fourd import StaticModel, load_model

    test = str(scene / "transforms_test.json")

    def fails(args, *words):
        assert run(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and all(w in err for w in words), err

    out = tmp_path / "r"
    fails(
        ["render4d", str(fitted), "--transforms", test, "-o", str(out), "--time", "1.5"], "[0, 1]"
    )
    fails(
        ["render4d", str(fitted), "--transforms", test, "-o", str(out), "--model", "dynamic3d"],
        "dynamic3d",
    )
    model = load_model(fitted)
    model.gaussians.params["scales"][0, 0] = float("nan")
    StaticModel(model.gaussians, model.meta).save(tmp_path / "nan.npz")
    fails(["render4d", str(tmp_path / "nan.npz"), "--transforms", test, "-o", str(out)], "NaN")
    fails(["export4d", str(fitted), "-o", str(tmp_path / "x"), "--format", "obj"], "format")
    assert not out.exists() and not (tmp_path / "x").exists()
    # inconsistent image sizes in a scene
    import shutil

    from motion4d.io.image import write_image

    bad = tmp_path / "bad"
    shutil.copytree(scene, bad)
    data = json.loads((bad / "transforms_train.json").read_text())
    first = data["frames"][0]["file_path"][2:] + ".png"
    for fr in data["frames"]:
        fr.pop("w", None)
        fr.pop("h", None)
    data.pop("w")
    data.pop("h")
    (bad / "transforms_train.json").write_text(json.dumps(data))
    write_image(bad / first, np.zeros((10, 16, 3)))
    fails(["fit4d", str(bad), "-o", str(tmp_path / "o")], "size")
    assert not (tmp_path / "o").exists()
    fails(["fit4d", str(scene), "-o", str(fitted)], "not empty")


def test_render4d_dnerf_test_file_without_size(fitted, scene, tmp_path, capsys):
    # issue 12: real D-NeRF transforms_test.json files carry only camera_angle_x and
    # file_path (+ transform_matrix, time); the size comes from the first image, the
    # training split beside the file, or --size
    from motion4d.io.image import read_image

    data = json.loads((scene / "transforms_test.json").read_text())
    bare = {"camera_angle_x": data["camera_angle_x"], "frames": data["frames"]}
    assert "w" not in bare and "fl_x" not in bare
    beside = tmp_path / "beside"  # no test images, the training split beside it
    beside.mkdir()
    (beside / "transforms_test.json").write_text(json.dumps(bare))
    (beside / "transforms_train.json").write_text((scene / "transforms_train.json").read_text())
    name = data["frames"][0]["file_path"][2:] + ".png"
    out = tmp_path / "r1"
    assert (
        run(
            [
                "render4d",
                str(fitted),
                "--transforms",
                str(beside / "transforms_test.json"),
                "-o",
                str(out),
            ]
        )
        == 0
    )
    assert read_image(out / name).shape == (16, 16, 3)
    alone = tmp_path / "alone"  # neither images nor training split: --size
    alone.mkdir()
    (alone / "transforms_test.json").write_text(json.dumps(bare))
    args = ["render4d", str(fitted), "--transforms", str(alone / "transforms_test.json")]
    assert run([*args, "-o", str(tmp_path / "r2")]) == 2
    assert "size" in capsys.readouterr().err and not (tmp_path / "r2").exists()
    assert run([*args, "-o", str(tmp_path / "r3"), "--size", "20x10"]) == 0
    assert read_image(tmp_path / "r3" / name).shape == (10, 20, 3)
    with_images = tmp_path / "imgs"  # the first test image gives the size
    with_images.mkdir()
    (with_images / "transforms_test.json").write_text(json.dumps(bare))
    for fr in data["frames"]:
        src = scene / (fr["file_path"][2:] + ".png")
        dst = with_images / (fr["file_path"][2:] + ".png")
        dst.parent.mkdir(parents=True, exist_ok=True)
        dst.write_bytes(src.read_bytes())
    args = ["render4d", str(fitted), "--transforms", str(with_images / "transforms_test.json")]
    assert run([*args, "-o", str(tmp_path / "r4")]) == 0
    assert read_image(tmp_path / "r4" / name).shape == (16, 16, 3)
