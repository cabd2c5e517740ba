import json

import numpy as np
import pytest
from cli_clips import write_frames

from motion4d.cli import run
from motion4d.io import read_image, write_image
from motion4d.synth import make_object_video


@pytest.fixture(scope="module")
def clip(tmp_path_factory, layered_seq):
    d = write_frames(tmp_path_factory.mktemp("clip"), layered_seq.frames)
    one = write_frames(tmp_path_factory.mktemp("one"), layered_seq.frames[:1])
    return d, one


def test_compress_decompress(clip, tmp_path, capsys):
    d, _ = clip
    out = tmp_path / "c.m4c"
    assert run(["compress", str(d), "-o", str(out), "-q", "4"]) == 0, capsys.readouterr().err
    assert "3 frames" in capsys.readouterr().out
    assert run(["decompress", str(out), "-o", str(tmp_path / "d.mp4")]) == 0
    assert (tmp_path / "d.mp4").stat().st_size > 0
    capsys.readouterr()
    assert run(["compress", "--list-methods"]) == 0
    assert capsys.readouterr().out.split()[0] == "blocks"


def test_bad_input_one_line_exit_2(clip, tmp_path, capsys):
    d, one = clip
    cases = [
        ["compress", str(one), "-o", str(tmp_path / "x.m4c")],
        ["compress", str(d), "-o", str(tmp_path / "x.m4c"), "--mode", "sprits"],
        ["describe", str(one), "-o", str(tmp_path / "x.json")],
        ["describe", str(d), "-o", str(tmp_path / "x.txt")],
        ["index", str(one), "-o", str(tmp_path / "x.npz")],
        ["decompress", str(d / "f0.png"), "-o", str(tmp_path / "x.mp4")],
    ]
    for argv in cases:
        capsys.readouterr()
        assert run(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("error:") and "\n" not in err, (argv, err)
    assert list(tmp_path.iterdir()) == []


def test_describe_run_dir_needs_the_video(clip, tmp_path, capsys):
    d, _ = clip
    run_dir = tmp_path / "seg"
    run_dir.mkdir()
    for t in range(3):
        write_image(run_dir / f"labels_{t:05d}.png", np.zeros((48, 64), np.uint8))
    assert run(["describe", str(run_dir), "-o", str(tmp_path / "d.xml")]) == 2
    assert "--video" in capsys.readouterr().err
    argv = [
        "describe",
        str(run_dir),
        "--video",
        str(d),
        "-o",
        str(tmp_path / "d.xml"),
        "--flow-method",
        "lucas-kanade",
    ]
    assert run(argv) == 0, capsys.readouterr().err
    assert "<MovingRegion" in (tmp_path / "d.xml").read_text()


def test_index_and_query(tmp_path, capsys):
    video = make_object_video(num_objects=1, num_shots=2, shot_length=3, rng=1)
    frames = write_frames(tmp_path / "frames", video.frames)
    write_image(tmp_path / "q.png", video.queries[0])
    index = tmp_path / "i.npz"
    assert run(["index", str(frames), "-o", str(index)]) == 0, capsys.readouterr().err
    capsys.readouterr()
    x, y, w, h = video.query_boxes[0]
    box = f"{x:.1f},{y:.1f},{w:.1f},{h:.1f}"
    assert run(["query", str(index), str(tmp_path / "q.png"), "--box", box, "--json"]) == 0
    hits = json.loads(capsys.readouterr().out)
    assert video.present[hits[0]["frame"], 0]
    qw = read_image(tmp_path / "q.png").shape[1]
    assert run(["query", str(index), str(tmp_path / "q.png"), "--box", f"{qw - 5},0,20,20"]) == 2
    assert "outside" in capsys.readouterr().err
    with np.load(index, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(bytes(arrays["header"]).decode())
    arrays["header"] = np.frombuffer(json.dumps({**header, "version": 0}).encode(), np.uint8)
    with open(tmp_path / "old.npz", "wb") as fh:
        np.savez(fh, **arrays)
    assert run(["query", str(tmp_path / "old.npz"), str(tmp_path / "q.png"), "--box", box]) == 2
    err = capsys.readouterr().err.strip()
    assert "version 0" in err and "\n" not in err
