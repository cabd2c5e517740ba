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
    assert "2 times" in capsys.readouterr().err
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
def test_dynamic_models_fit_render_export(model, tmp_path):
    root = tmp_path / "dyn"
    args = ["synth-scene", "-o", str(root), "--scene", "rigid", "--views", "2"]
    assert run([*args, "--frames", "2", "--size", "16"]) == 0
    out = tmp_path / "model"
    assert run(["fit4d", str(root), "-o", str(out), "--model", model, "--iters", "12"]) == 0
    traj = np.load(out / "trajectories.npz")
    assert traj["means"].shape[0] == len(traj["times"]) == 2
    assert np.isfinite(traj["means"]).all()
    renders = tmp_path / "renders"
    test = root / "transforms_test.json"
    assert run(["render4d", str(out), "--transforms", str(test), "-o", str(renders)]) == 0
    frames = json.loads(test.read_text())["frames"]
    assert all((renders / (fr["file_path"][2:] + ".png")).is_file() for fr in frames)
