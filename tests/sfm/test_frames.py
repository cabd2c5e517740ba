import numpy as np
import pytest

pytest.importorskip("pycolmap")

from motion4d.sfm.frames import motion_path, select_frames, sharpness
from motion4d.types import Tracks


def moving_tracks(num_frames, speed, n=50, life=None):
    """Features sliding right at `speed` px/frame; each lives `life` frames (all by default)."""
    rng = np.random.default_rng(0)
    start = rng.uniform(20, 80, (n, 2))
    t = np.arange(num_frames)[:, None, None]
    pts = (start[None] + speed * t * np.array([1.0, 0.0])).astype(np.float32)
    if life is None:
        return Tracks(pts, np.ones((num_frames, n), bool))
    # feature j lives frames [j mod T, j mod T + life): a tracker that loses them fast
    begin = np.arange(n)[None, :] % num_frames
    vis = (t[:, :, 0] >= begin) & (t[:, :, 0] < begin + life)
    pts[~vis] = np.nan
    return Tracks(pts, vis)


def alternating_blur(num_frames, size=100):
    frames = np.zeros((num_frames, size, size), np.float32)
    rng = np.random.default_rng(1)
    for i in range(num_frames):
        frames[i] = rng.uniform(0, 1, (size, size)) * (1.0 if i % 2 == 0 else 0.2)
    return frames


def test_keyframes_every_min_parallax_pixels_and_sharpest_between_the_bounds():
    frames = alternating_blur(21)
    tracks = moving_tracks(21, 1.0)
    sel = select_frames(frames, min_parallax=5.0, max_parallax=5.0, tracks=tracks)
    np.testing.assert_array_equal(sel.indices, [0, 5, 10, 15, 20])
    np.testing.assert_allclose(sel.parallax, 5.0)
    # between 5 and 10 px of motion the sharper (even) frames are kept
    sel = select_frames(frames, min_parallax=5.0, tracks=tracks)
    assert all(i % 2 == 0 for i in sel.indices)
    assert np.all((sel.parallax >= 5.0) & (sel.parallax < 10.0))
    assert sharpness(frames[0]) > sharpness(frames[1])


def test_features_lost_fast_do_not_force_keyframes():
    # the tracker keeps each feature 3 frames (a blurred, shaking video): the
    # keyframes must still follow the motion (every ~5 px), not the track losses
    frames = alternating_blur(41)
    tracks = moving_tracks(41, 1.0, n=200, life=3)
    np.testing.assert_allclose(np.diff(motion_path(tracks, lost=100.0)), 1.0)
    sel = select_frames(frames, min_parallax=5.0, max_parallax=5.0, tracks=tracks)
    np.testing.assert_array_equal(sel.indices, np.arange(0, 41, 5))


def test_a_step_where_every_feature_is_lost_counts_as_a_whole_view():
    tracks = moving_tracks(10, 1.0)
    pts = np.array(tracks.points)
    pts[5:] += 30.0  # a cut: new features after frame 4 ...
    pts[5:, :25] = np.nan
    pts[:5, 25:] = np.nan  # ... none tracked across it
    path = motion_path(Tracks(pts, np.isfinite(pts[..., 0])), lost=100.0)
    np.testing.assert_allclose(np.diff(path), [1, 1, 1, 1, 100, 1, 1, 1, 1])


def test_max_frames_spreads_keyframes_over_the_whole_video():
    frames = alternating_blur(61)
    tracks = moving_tracks(61, 1.0)
    full = select_frames(frames, min_parallax=2.0, tracks=tracks)
    few = select_frames(frames, min_parallax=2.0, max_frames=6, tracks=tracks)
    assert full.indices.size > 6 >= few.indices.size >= 4
    assert few.indices[0] == 0 and few.indices[-1] >= 45  # the end of the video is kept
    assert few.parallax.max() < 2 * few.parallax.min() + 2  # evenly spread
    assert all(i % 2 == 0 for i in few.indices)  # and still the sharp frames


def test_near_duplicates_and_too_short_videos_are_refused():
    frames = np.zeros((10, 50, 50), np.float32)
    with pytest.raises(ValueError, match="too short"):
        select_frames(frames, min_parallax=5.0, tracks=moving_tracks(10, 0.0))
    with pytest.raises(ValueError, match="too short"):
        select_frames(frames[:2])
    with pytest.raises(ValueError, match="max_parallax"):
        select_frames(frames, min_parallax=5.0, max_parallax=2.0, tracks=moving_tracks(10, 1.0))
