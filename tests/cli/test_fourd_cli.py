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
    assert run(["fit4d", str(scene), "-o", str(tmp_path / "o"), "--model", "gauss4d"]) == 2
    assert "--model" in capsys.readouterr().err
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
