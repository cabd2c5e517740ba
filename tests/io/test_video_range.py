"""Frame ranges of `VideoReader` (``start``, ``frames``) and of the CLI's video commands."""

import numpy as np
import pytest

from motion4d.cli import run
from motion4d.io import VideoReader, write_image
from motion4d.synth import make_layered_sequence


def _frames(num=40, h=32, w=48):
    """Frames whose mean brightness encodes their index (survives lossy coding)."""
    out = []
    for t in range(num):
        f = np.full((h, w, 3), 20 + 5 * t, np.uint8)
        f[4:12, 4 + t % 30 : 12 + t % 30] = 255 - 5 * t
        out.append(f)
    return out


def _write_mp4(path, frames, fps=10, gop=8):
    """H.264 with a key frame every `gop` frames, so a seek lands before `start`."""
    from fractions import Fraction

    import av

    with av.open(str(path), mode="w") as container:
        stream = container.add_stream("libx264", rate=Fraction(fps))
        stream.width, stream.height = frames[0].shape[1], frames[0].shape[0]
        stream.pix_fmt = "yuv420p"
        stream.gop_size = gop
        stream.options = {"crf": "10", "preset": "veryfast", "keyint_min": str(gop)}
        for f in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(f, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    d = tmp_path_factory.mktemp("range")
    frames = _frames()
    _write_mp4(d / "v.mp4", frames)
    folder = d / "imgs"
    folder.mkdir()
    seq = make_layered_sequence(height=48, width=64, num_frames=6, rng=0)
    for t, f in enumerate(seq.frames):
        write_image(folder / f"{t:03d}.png", f)
    return d / "v.mp4", folder, frames


def _index(frame):
    return round((float(frame[16:, :, 0].mean()) - 20) / 5)


@pytest.mark.parametrize("start", [0, 1, 9, 17, 33])
def test_video_range_yields_the_same_frames_as_a_full_decode(clip, start):
    video, _, _ = clip
    full = list(VideoReader(video))
    part = list(VideoReader(video, start=start, frames=5))
    assert len(part) == 5
    assert [_index(f) for f in part] == list(range(start, start + 5))
    for a, b in zip(part, full[start : start + 5], strict=True):
        assert np.array_equal(a, b)


def test_range_to_the_end_and_past_it(clip):
    video, folder, _ = clip
    assert [_index(f) for f in VideoReader(video, start=36)] == [36, 37, 38, 39]
    assert list(VideoReader(video, start=100)) == []
    assert VideoReader(video, start=36).frame_count == 4
    assert VideoReader(video, start=30, frames=3).frame_count == 3
    full = list(VideoReader(folder))
    imgs = VideoReader(folder, start=4, frames=5)
    assert imgs.frame_count == 2
    part = list(imgs)
    assert len(part) == 2 and all(np.array_equal(a, b) for a, b in zip(part, full[4:], strict=True))


@pytest.mark.parametrize(("kwargs", "match"), [({"start": -1}, "start"), ({"frames": 0}, "frames")])
def test_bad_range_is_a_value_error(clip, kwargs, match):
    with pytest.raises(ValueError, match=match):
        VideoReader(clip[0], **kwargs)


def test_flow_track_segment_read_only_the_range(clip, tmp_path, capsys):
    video, folder, _ = clip
    assert (
        run(
            [
                "flow",
                str(video),
                "-o",
                str(tmp_path / "f"),
                "-m",
                "lucas-kanade",
                "--start",
                "20",
                "--frames",
                "3",
            ]
        )
        == 0
    )
    assert sorted(p.name for p in (tmp_path / "f").glob("*.flo")) == [
        "flow_00000.flo",
        "flow_00001.flo",
    ]
    out = tmp_path / "t.npz"
    assert run(["track", str(folder), "-o", str(out), "--start", "1", "--frames", "4"]) == 0
    with np.load(out) as data:
        assert data["points"].shape[0] == 4
    seg = tmp_path / "s"
    assert (
        run(
            [
                "segment",
                str(folder),
                "-o",
                str(seg),
                "--layers",
                "4",
                "--start",
                "3",
                "--frames",
                "3",
            ]
        )
        == 0
    )
    assert len(list(seg.glob("labels_*.png"))) == 3
    capsys.readouterr()


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--start", "-2"], "--start must be >= 0"),
        (["--frames", "0"], "--frames must be >= 1"),
        (["--start", "39"], r"\(frames 39-end\) has 1 frame"),
    ],
)
def test_bad_ranges_exit_2(clip, tmp_path, capsys, args, match):
    import re

    video, _, _ = clip
    assert run(["flow", str(video), "-o", str(tmp_path / "f"), "-m", "lucas-kanade", *args]) == 2
    err = capsys.readouterr().err
    assert re.search(match, err), err
    assert not (tmp_path / "f").exists() or not list((tmp_path / "f").iterdir())


def test_real_clip_range_matches_a_full_decode(shared_data):
    """cup.mp4 (640x480 H.264): frames 60-64 by seeking equal those of a full decode."""
    video = shared_data / "videos" / "cup.mp4"
    if not video.is_file():
        pytest.skip("cup.mp4 not available")
    full = list(VideoReader(video, frames=65))[60:]
    part = list(VideoReader(video, start=60, frames=5))
    assert len(part) == 5
    assert all(np.array_equal(a, b) for a, b in zip(part, full, strict=True))
