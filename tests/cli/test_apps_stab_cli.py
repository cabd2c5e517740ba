"""CLI: stabilize, eval-stabilization and remove, including bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from motion4d.cli import run
from motion4d.io import VideoReader, VideoWriter, write_image
from motion4d.synth import make_shaky_video


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    video = make_shaky_video(height=96, width=128, num_frames=12, rng=3)
    d = tmp_path_factory.mktemp("apps")
    path = d / "shaky.mp4"
    with VideoWriter(path, fps=10, crf=12) as w:
        for f in video:
            w.write(f)
    masks = d / "masks"
    masks.mkdir()
    for t in range(video.num_frames):
        write_image(masks / f"{t:05d}.png", video.object_mask(t).astype(np.uint8) * 255)
    return path, masks


def test_stabilize_and_evaluate(tmp_path, clip, capsys):
    src, _ = clip
    out = tmp_path / "stable.mp4"
    rc = run(["stabilize", str(src), "-o", str(out), "--window", "8", "--smoothing", "l1"])
    assert rc == 0, capsys.readouterr().err
    assert sum(1 for _ in VideoReader(out)) == 12
    capsys.readouterr()
    rc = run(["eval-stabilization", str(src), str(out), "--json", "--stride", "4"])
    assert rc == 0, capsys.readouterr().err
    metrics = json.loads(capsys.readouterr().out)
    assert 0.8 < metrics["cropping_scale"] <= 1.0 and metrics["num_frames"] == 12
    assert run(["stabilize", "--list-methods"]) == 0
    assert "similarity" in capsys.readouterr().out


def test_remove_with_masks(tmp_path, clip, capsys):
    src, masks = clip
    out = tmp_path / "removed.mp4"
    rc = run(["remove", str(src), "--mask", str(masks), "-o", str(out), "--radius", "4"])
    assert rc == 0, capsys.readouterr().err
    assert sum(1 for _ in VideoReader(out)) == 12


def test_bad_input_exits_2_without_output(tmp_path, clip, capsys):
    src, masks = clip
    one = tmp_path / "one.mp4"
    with VideoWriter(one) as w:
        w.write(np.zeros((32, 32, 3), np.uint8))
    out = tmp_path / "out.mp4"
    cases = [
        ["stabilize", str(one), "-o", str(out)],
        ["stabilize", str(src), "-o", str(out), "--smoothing", "median"],
        ["remove", str(one), "--mask", str(masks), "-o", str(out)],
        ["remove", str(src), "-o", str(out)],
        ["remove", str(src), "--layer", "0", "-o", str(out)],
    ]
    few = tmp_path / "few"
    few.mkdir()
    for t in range(3):
        write_image(few / f"{t}.png", np.zeros((96, 128), np.uint8))
    cases.append(["remove", str(src), "--mask", str(few), "-o", str(out)])
    small = tmp_path / "small"
    small.mkdir()
    for t in range(12):
        write_image(small / f"{t:02d}.png", np.zeros((20, 20), np.uint8))
    cases.append(["remove", str(src), "--mask", str(small), "-o", str(out)])
    for argv in cases:
        capsys.readouterr()
        assert run(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("error:") and "\n" not in err, (argv, err)
        assert not out.exists() and not list(tmp_path.glob(".out*")), argv
