import numpy as np
import pytest

pytest.importorskip("pycolmap")

from motion4d.sfm.frames import select_frames, sharpness
from motion4d.types import Tracks


def moving_tracks(num_frames, speed, n=50):
    rng = np.random.default_rng(0)
    start = rng.uniform(20, 80, (n, 2))
    t = np.arange(num_frames)[:, None, None]
    pts = (start[None] + speed * t * np.array([1.0, 0.0])).astype(np.float32)
    return Tracks(pts, np.ones((num_frames, n), bool))


def test_keyframes_every_min_parallax_pixels_and_sharpest_in_window():
    frames = np.zeros((21, 100, 100), np.float32)
    rng = np.random.default_rng(1)
    for i in range(21):
        frames[i] = rng.uniform(0, 1, (100, 100)) * (1.0 if i % 2 == 0 else 0.2)
    sel = select_frames(frames, min_parallax=5.0, window=1, tracks=moving_tracks(21, 1.0))
    np.testing.assert_array_equal(sel.indices, [0, 5, 10, 15, 20])
    np.testing.assert_allclose(sel.parallax, 5.0)
    # with a window of 2 the sharper (even) frame of each pair is kept
    sel = select_frames(frames, min_parallax=5.0, window=2, tracks=moving_tracks(21, 1.0))
    assert all(i % 2 == 0 for i in sel.indices)
    assert sharpness(frames[0]) > sharpness(frames[1])


def test_near_duplicates_and_too_short_videos_are_refused():
    frames = np.zeros((10, 50, 50), np.float32)
    with pytest.raises(ValueError, match="too short"):
        select_frames(frames, min_parallax=5.0, tracks=moving_tracks(10, 0.0))
    with pytest.raises(ValueError, match="too short"):
        select_frames(frames[:2])
