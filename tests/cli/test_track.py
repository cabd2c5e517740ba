import numpy as np
import pytest
from cli_clips import write_frames

import motion4d.cli.track  # noqa: F401  (registers the command)
from motion4d.cli import run
from motion4d.io import VideoWriter, write_image
from motion4d.synth import make_layered_sequence
from motion4d.track import load_tracks


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    seq = make_layered_sequence(height=96, width=128, num_frames=5, rng=1)
    path = tmp_path_factory.mktemp("vid") / "clip.mp4"
    with VideoWriter(path, fps=10) as w:
        for f in seq.frames:
            w.write(f)
    return path


@pytest.mark.parametrize("method", ["klt", "sift"])
def test_track_writes_npz_and_overlay(tmp_path, video, method, capsys):
    out = tmp_path / "tracks.npz"
    ov = tmp_path / "overlay.mp4"
    rc = run(["track", str(video), "-o", str(out), "--method", method, "--overlay", str(ov)])
    assert rc == 0, capsys.readouterr().err
    tracks = load_tracks(out)
    assert tracks.num_frames == 5 and tracks.num_points > 0
    assert ov.stat().st_size > 0
    assert "wrote" in capsys.readouterr().out


def test_particles_on_an_image_folder(tmp_path, capsys):
    seq = make_layered_sequence(height=40, width=48, num_frames=3, rng=2)
    d = write_frames(tmp_path / "frames", seq.frames)
    out = tmp_path / "p.npz"
    rc = run(
        [
            "track",
            str(d),
            "-o",
            str(out),
            "-m",
            "particles",
            "--spacing",
            "6",
            "--flow-method",
            "lucas-kanade",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    assert load_tracks(out).num_points > 20


def test_list_methods(capsys):
    assert run(["track", "--list-methods"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines] == ["klt", "particles", "sift", "orb", "mser"]


def _error(capsys, argv):
    rc = run(argv)
    err = capsys.readouterr().err
    return rc, err


def test_bad_input(tmp_path, video, capsys):
    out = tmp_path / "t.npz"
    rc, err = _error(capsys, ["track", str(video), "-o", str(out), "--method", "magic"])
    assert rc == 2 and "unknown tracking method" in err
    rc, err = _error(capsys, ["track", str(tmp_path / "missing.mp4"), "-o", str(out)])
    assert rc == 2 and "no such video" in err
    one = tmp_path / "one"
    one.mkdir()
    write_image(one / "a.png", np.zeros((16, 16, 3), np.float32))
    rc, err = _error(capsys, ["track", str(one), "-o", str(out)])
    assert rc == 2 and "at least 2" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    rc, err = _error(capsys, ["track", str(empty), "-o", str(out)])
    assert rc == 2 and "no image files" in err
    sizes = tmp_path / "sizes"
    sizes.mkdir()
    write_image(sizes / "a.png", np.zeros((16, 16, 3), np.float32))
    write_image(sizes / "b.png", np.zeros((20, 16, 3), np.float32))
    rc, err = _error(capsys, ["track", str(sizes), "-o", str(out)])
    assert rc == 2 and "change size" in err
    rc, err = _error(capsys, ["track", str(video), "-o", str(tmp_path / "t.txt")])
    assert rc == 2 and ".npz" in err
    rc, err = _error(capsys, ["track", str(video), "-o", str(tmp_path / "nodir" / "t.npz")])
    assert rc == 2 and "directory" in err
    rc, err = _error(capsys, ["track", str(video), "-o", str(out), "--spacing", "4"])
    assert rc == 2 and "particles" in err
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00" * 100)
    rc, err = _error(capsys, ["track", str(bad), "-o", str(out)])
    assert rc == 2 and err.count("\n") == 1
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.mp4", "empty", "one", "sizes"]
