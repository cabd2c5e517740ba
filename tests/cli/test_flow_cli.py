import json

import numpy as np
import pytest
from cli_clips import write_frames

from motion4d.cli import run
from motion4d.flow import METHODS
from motion4d.io import VideoWriter, read_flo, write_flo, write_image
from motion4d.synth import make_layered_sequence


@pytest.fixture(scope="module")
def pair(tmp_path_factory, layered_seq):
    d = write_frames(tmp_path_factory.mktemp("pair"), layered_seq.frames)
    write_flo(d / "gt.flo", layered_seq.flows[0])
    return d, layered_seq


def _lines(capsys):
    out, err = capsys.readouterr()
    return out.strip().splitlines(), err


def test_list_methods_default_first(capsys):
    assert run(["flow", "--list-methods"]) == 0
    lines, _ = _lines(capsys)
    assert [line.split()[0] for line in lines] == list(METHODS)
    assert all(line.endswith(METHODS[line.split()[0]].summary) for line in lines)


def test_flow_two_images_with_viz_and_eval(pair, tmp_path, capsys):
    d, seq = pair
    out, viz = tmp_path / "o.flo", tmp_path / "o.png"
    args = ["flow", str(d / "f0.png"), str(d / "f1.png"), "-o", str(out), "--viz", str(viz)]
    assert run([*args, "--method", "lucas-kanade"]) == 0
    flow = read_flo(out)
    assert flow.shape == (48, 64, 2) and viz.stat().st_size > 0
    capsys.readouterr()
    assert run(["eval-flow", str(out), str(d / "gt.flo"), "--json"]) == 0
    lines, _ = _lines(capsys)
    res = json.loads(lines[-1])
    assert set(res) == {"epe", "aae", "fl", "num_valid"} and res["epe"] < 1.0
    assert run(["eval-flow", str(out), str(d / "gt.flo")]) == 0
    lines, _ = _lines(capsys)
    assert lines[-1].startswith("EPE ")


def test_flow_video_writes_flo_per_pair_and_mp4(tmp_path, capsys):
    seq = make_layered_sequence(height=32, width=48, num_frames=4, rng=1)
    video = tmp_path / "in.mp4"
    with VideoWriter(video, fps=5) as w:
        for f in seq.frames:
            w.write(f)
    out = tmp_path / "out"
    assert run(["flow", str(video), "-o", str(out), "-m", "lucas-kanade"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["flow.mp4", "flow_00000.flo", "flow_00001.flo", "flow_00002.flo"]


def test_flow_image_folder(pair, tmp_path):
    d, _ = pair
    frames = tmp_path / "frames"
    frames.mkdir()
    for t in range(3):
        (frames / f"{t}.png").write_bytes((d / f"f{t}.png").read_bytes())
    assert run(["flow", str(frames), "-o", str(tmp_path / "o"), "-m", "horn-schunck"]) == 0
    assert len(list((tmp_path / "o").glob("*.flo"))) == 2


def _error(capsys):
    _, err = capsys.readouterr()
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize(
    "make_args, match",
    [
        (
            lambda d, t: [
                "flow",
                str(d / "f0.png"),
                str(d / "f1.png"),
                "-o",
                str(t / "no" / "x.flo"),
            ],
            "does not exist",
        ),
        (
            lambda d, t: [
                "flow",
                str(d / "f0.png"),
                str(d / "f1.png"),
                "-o",
                str(t / "x.flo"),
                "-m",
                "nope",
            ],
            "unknown flow method",
        ),
        (
            lambda d, t: [
                "flow",
                str(d / "f0.png"),
                str(t / "missing.png"),
                "-o",
                str(t / "x.flo"),
            ],
            "no such file",
        ),
        (
            lambda d, t: ["flow", str(d / "f0.png"), str(t / "junk.png"), "-o", str(t / "x.flo")],
            "not a readable image",
        ),
        (
            lambda d, t: ["flow", str(d / "f0.png"), str(t / "small.png"), "-o", str(t / "x.flo")],
            "differ in size",
        ),
        (
            lambda d, t: ["flow", str(t / "tiny.png"), str(t / "tiny.png"), "-o", str(t / "x.flo")],
            "at least",
        ),
        (lambda d, t: ["flow", str(t / "one.mp4"), "-o", str(t / "vid")], "1 frame"),
        (lambda d, t: ["flow", str(t / "empty.mp4"), "-o", str(t / "vid")], "not a readable video"),
        (lambda d, t: ["eval-flow", str(t / "junk.flo"), str(d / "gt.flo")], "bad tag"),
        (
            lambda d, t: ["flow", str(d / "f0.png"), str(t / "half.png"), "-o", str(t / "x.flo")],
            "not a readable image",
        ),
        (lambda d, t: ["flow", str(t / "emptydir"), "-o", str(t / "vid")], "no image files"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_no_output(pair, tmp_path, capsys, make_args, match):
    d, _ = pair
    (tmp_path / "junk.png").write_bytes(b"garbage")
    (tmp_path / "junk.flo").write_bytes(b"garbage-garbage")
    (tmp_path / "empty.mp4").write_bytes(b"")
    (tmp_path / "emptydir").mkdir()
    png = (d / "f0.png").read_bytes()
    (tmp_path / "half.png").write_bytes(png[: len(png) // 2])
    write_image(tmp_path / "small.png", np.zeros((10, 10)))
    write_image(tmp_path / "tiny.png", np.zeros((1, 1)))
    with VideoWriter(tmp_path / "one.mp4") as w:
        w.write(np.zeros((16, 16, 3), np.uint8))
    before = set(tmp_path.rglob("*"))
    capsys.readouterr()
    assert run(make_args(d, tmp_path)) == 2
    assert match in _error(capsys)
    assert set(tmp_path.rglob("*")) - before <= {tmp_path / "vid"}
    assert not list(tmp_path.glob("vid/*"))
    assert not list(tmp_path.rglob("*.part*"))


def test_nan_pixels_in_a_16bit_tiff_are_rejected(tmp_path, capsys):
    import cv2

    img = np.full((8, 8), np.nan, np.float32)
    cv2.imwrite(str(tmp_path / "nan.tif"), img)
    code = run(
        [
            "flow",
            str(tmp_path / "nan.tif"),
            str(tmp_path / "nan.tif"),
            "-o",
            str(tmp_path / "x.flo"),
        ]
    )
    assert code == 2 and "NaN" in _error(capsys)
    assert not (tmp_path / "x.flo").exists()


def test_unknown_option_exits_2(capsys):
    assert run(["flow", "--bogus"]) == 2


@pytest.mark.parametrize("suffix", [".png", ".ppm"])
def test_one_image_is_refused_as_a_single_image(pair, tmp_path, capsys, suffix):
    d, seq = pair
    one = tmp_path / f"one{suffix}"
    write_image(one, seq.frames[0])
    assert run(["flow", str(one), "-o", str(tmp_path / "out")]) == 2
    _, err = _lines(capsys)
    assert "is a single image; give two images or a video" in err
    assert not (tmp_path / "out").exists()
