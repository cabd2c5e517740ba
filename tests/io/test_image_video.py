import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motion4d.io import (
    VideoReader,
    VideoWriter,
    fit_size,
    read_frames,
    read_image,
    resize_images,
    write_image,
)


def test_image_round_trip_png(tmp_path):
    img = np.random.default_rng(0).uniform(size=(6, 5, 3)).astype(np.float32)
    write_image(tmp_path / "a.png", img)
    back = read_image(tmp_path / "a.png")
    assert back.shape == (6, 5, 3) and back.dtype == np.float32
    assert np.abs(back - img).max() <= 0.5 / 255 + 1e-6
    gray = read_image(tmp_path / "a.png", gray=True)
    assert gray.shape == (6, 5)


def test_decode_image_file_gives_opencv_pixels_and_names_the_file_kind(tmp_path):
    from motion4d.io.image import decode_image_file

    img = (np.arange(4 * 5 * 3).reshape(4, 5, 3) * 4).astype(np.uint8)
    write_image(tmp_path / "a.png", img)
    raw = decode_image_file(tmp_path / "a.png")
    assert raw.dtype == np.uint8 and np.array_equal(raw[..., ::-1], img)  # BGR, lossless
    with pytest.raises(FileNotFoundError, match="no such label map"):
        decode_image_file(tmp_path / "missing.png", "label map")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(ValueError, match="is empty"):
        decode_image_file(tmp_path / "empty.png")


def test_read_image_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_image(tmp_path / "missing.png")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(ValueError, match="empty"):
        read_image(tmp_path / "empty.png")
    (tmp_path / "junk.png").write_bytes(b"not an image at all")
    with pytest.raises(ValueError, match="not a readable image"):
        read_image(tmp_path / "junk.png")


def test_truncated_png_is_rejected(tmp_path):
    write_image(tmp_path / "a.png", np.random.default_rng(0).uniform(size=(32, 32, 3)))
    data = (tmp_path / "a.png").read_bytes()
    (tmp_path / "b.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError):
        read_image(tmp_path / "b.png")


def test_video_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    frames = [np.full((33, 47, 3), v, np.uint8) for v in (10, 120, 240)]
    frames[1][5:15, 5:15] = rng.integers(0, 255, (10, 10, 3))
    with VideoWriter(tmp_path / "v.mp4", fps=12) as w:
        for f in frames:
            w.write(f)
    reader = VideoReader(tmp_path / "v.mp4")
    assert reader.kind == "video" and abs(reader.fps - 12) < 1e-6
    back = list(reader)
    assert len(back) == 3
    assert back[0].shape == (34, 48, 3)  # padded to even size for yuv420p
    for a, b in zip(frames, back, strict=True):
        assert abs(float(a[20:30, 20:40].mean()) - float(b[20:30, 20:40].mean())) < 3


def test_video_writer_discards_file_on_error(tmp_path):
    with pytest.raises(RuntimeError), VideoWriter(tmp_path / "v.mp4") as w:
        w.write(np.zeros((8, 8, 3), np.uint8))
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_video_writer_rejects_size_change(tmp_path):
    with pytest.raises(ValueError, match="size changed"), VideoWriter(tmp_path / "v.mp4") as w:
        w.write(np.zeros((8, 8, 3), np.uint8))
        w.write(np.zeros((10, 8, 3), np.uint8))
    assert list(tmp_path.iterdir()) == []


def test_image_folder_and_glob_stream_in_order(tmp_path):
    for i in range(3):
        write_image(tmp_path / f"f{i:02d}.png", np.full((4, 5), i / 10, np.float32))
    vals = [int(f[0, 0, 0]) for f in read_frames(tmp_path)]
    assert vals == [0, 26, 51]
    assert len(list(read_frames(str(tmp_path / "f0[01].png")))) == 2


def test_an_image_folder_lists_the_same_files_for_video_and_sfm(tmp_path):
    from motion4d.io.image import image_files
    from motion4d.sfm._common import list_images

    for name, v, shape in (
        ("b.ppm", 0.2, (4, 5, 3)),
        ("a.png", 0.1, (4, 5)),
        ("c.PGM", 0.3, (4, 5)),
    ):
        write_image(tmp_path / name, np.full(shape, v, np.float32))
    (tmp_path / "notes.txt").write_text("not an image")
    (tmp_path / "d.png").mkdir()  # a folder, not an image file
    assert [p.name for p in image_files(tmp_path)] == ["a.png", "b.ppm", "c.PGM"]
    assert list_images(tmp_path) == ["a.png", "b.ppm", "c.PGM"]
    assert [int(f[0, 0, 0]) for f in read_frames(tmp_path)] == [26, 51, 77]


def test_reader_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        VideoReader(tmp_path / "missing.mp4")
    with pytest.raises(ValueError, match="no image files"):
        VideoReader(tmp_path)
    (tmp_path / "bad.mp4").write_bytes(b"\0" * 100)
    with pytest.raises(ValueError, match="not a readable video"):
        VideoReader(tmp_path / "bad.mp4")
    sub = tmp_path / "sizes"
    sub.mkdir()
    write_image(sub / "a.png", np.zeros((4, 4)))
    write_image(sub / "b.png", np.zeros((5, 4)))
    with pytest.raises(ValueError, match="change size"):
        list(VideoReader(sub))


def test_real_clip_streams(shared_data):
    clip = shared_data / "videos" / "realshort.mp4"
    if not clip.is_file():
        pytest.skip("realshort.mp4 not available")
    n = sum(1 for f in VideoReader(clip) if f.shape == (240, 320, 3))
    assert n == 36  # README: 36 frames of 320x240


@settings(max_examples=40, deadline=None)
@given(st.binary(max_size=300))
def test_image_and_kitti_readers_reject_random_bytes(tmp_path_factory, data):
    from motion4d.io import read_kitti_flow

    p = tmp_path_factory.mktemp("fuzz") / "x.png"
    p.write_bytes(data)
    for reader in (read_image, read_kitti_flow):
        try:
            out = reader(p)
        except ValueError:
            continue
        assert out.ndim in (2, 3)


def test_fit_size_keeps_aspect_and_small_sizes():
    assert fit_size(480, 854, 640) == (360, 640)
    assert fit_size(100, 50, 640) == (100, 50)
    assert fit_size(480, 854, None) == (480, 854)


def test_resize_images_area_and_nearest():
    img = np.zeros((2, 4, 6, 3), np.float32)
    img[:, :, :3] = 1.0
    out = resize_images(img, (2, 3))
    assert out.shape == (2, 2, 3, 3)
    np.testing.assert_allclose(out[0, :, 0], 1.0)
    np.testing.assert_allclose(out[0, :, 2], 0.0)
    labels = np.arange(24, dtype=np.int32).reshape(1, 4, 6)
    up = resize_images(labels, (8, 12), nearest=True)
    assert set(np.unique(up)) == set(range(24))
    assert resize_images(labels, (4, 6)) is labels
    with pytest.raises(ValueError, match="images must have shape"):
        resize_images(np.zeros((4, 6)), (2, 3))
