"""Streaming stabilization on synthetic shaky videos with known camera paths."""

from __future__ import annotations

import numpy as np
import pytest

from motion4d.apps import StabilizeParams, Stabilizer, stabilize_frames
from motion4d.synth import make_shaky_video


def _jerk(paths, width, height):
    corners = np.array([[0, 0, 1], [width, 0, 1], [width, height, 1], [0, height, 1]], float)
    pts = np.einsum("tij,kj->tki", paths, corners)[..., :2]
    d2 = pts[2:] - 2 * pts[1:-1] + pts[:-2]
    return float(np.sqrt((d2**2).sum(-1).mean()))


@pytest.fixture(scope="module")
def video():
    return make_shaky_video(height=96, width=128, num_frames=36, shift_jitter=2.0, rng=5)


@pytest.mark.parametrize("smoothing", ["l1", "gaussian"])
def test_estimated_path_is_stabilized(video, smoothing):
    out = list(
        stabilize_frames(
            iter(video),
            smoothing=smoothing,
            sigma=4.0,
            window=24,
            lookahead=10,
            border="crop",
            crop_ratio=0.9,
        )
    )
    assert [o.index for o in out] == list(range(video.num_frames))
    warps = np.array([o.warp for o in out])
    w, h = video.width, video.height
    # the output path C_t W_t is far smoother than the input's (ground-truth cameras)
    assert _jerk(video.cameras @ warps, w, h) < 0.35 * _jerk(video.cameras, w, h)
    # crop mode never shows pixels from outside the input frame
    assert all(o.image.reshape(-1, 3).max(axis=1).min() > 0 for o in out)


def test_fill_border_mode_and_known_motion(video):
    out = list(
        stabilize_frames(iter(video), motions=video.motions, border="fill", window=16, lookahead=6)
    )
    assert len(out) == video.num_frames
    assert out[0].image.shape == (video.height, video.width, 3)
    warps = np.array([o.warp for o in out])
    w, h = video.width, video.height
    assert _jerk(video.cameras @ warps, w, h) < 0.2 * _jerk(video.cameras, w, h)
    # no black border: what leaves the input is filled from earlier output frames
    assert all(o.image.reshape(-1, 3).max(axis=1).min() > 0 for o in out)


def test_memory_is_constant_in_video_length():
    held = {}
    for n in (40, 120):
        v = make_shaky_video(height=16, width=24, num_frames=n, moving_object=False, rng=1)
        for smoothing in ("l1", "gaussian"):
            stab = Stabilizer(smoothing=smoothing, window=20, lookahead=8, sigma=3.0)
            count = 0
            for t in range(n):
                frame = np.full((16, 24, 3), 128, np.uint8)
                count += len(stab.push(frame, v.motions[t]))
            count += len(stab.flush())
            assert count == n
            held[(n, smoothing)] = stab.max_buffered
    assert held[(40, "l1")] == held[(120, "l1")] == 20
    assert held[(40, "gaussian")] == held[(120, "gaussian")] == 10


def test_bad_input():
    with pytest.raises(ValueError, match="did you mean 'gaussian'"):
        StabilizeParams(smoothing="gausian")
    with pytest.raises(ValueError, match="crop_ratio"):
        StabilizeParams(crop_ratio=1.5)
    with pytest.raises(ValueError, match="at least 2 frames"):
        list(stabilize_frames([np.zeros((20, 20, 3), np.uint8)]))
    stab = Stabilizer()
    stab.push(np.zeros((20, 20, 3), np.uint8), np.eye(3))
    with pytest.raises(ValueError, match="frame size changed"):
        stab.push(np.zeros((20, 22, 3), np.uint8), np.eye(3))
    with pytest.raises(ValueError, match="motion"):
        stab.push(np.zeros((20, 20, 3), np.uint8), np.full((3, 3), np.nan))


@pytest.mark.parametrize("smoothing", ["l1", "gaussian"])
def test_fill_border_comes_from_the_scene(smoothing):
    """Fill-mode borders show the scene at the output camera (taken from the next frames)."""
    import dataclasses

    v = make_shaky_video(
        height=96, width=128, num_frames=30, shift_jitter=3.0, moving_object=False, rng=7
    )
    out = list(
        stabilize_frames(
            iter(v), motions=v.motions, smoothing=smoothing, sigma=6.0, window=20, lookahead=8
        )
    )
    warps = np.array([o.warp for o in out])
    truth = dataclasses.replace(v, cameras=v.cameras @ warps)  # the scene seen by the output
    w, h = v.width, v.height
    ys, xs = np.mgrid[0:h, 0:w]
    pix = np.stack([xs, ys, np.ones_like(xs)], axis=-1).reshape(-1, 3).astype(float)
    errors, border = [], 0
    for t in range(5):  # the first frames: no earlier output to fill from
        src = pix @ warps[t].T
        src = src[:, :2] / src[:, 2:]
        outside = ((src < -0.5) | (src > [w - 0.5, h - 0.5])).any(axis=1).reshape(h, w)
        outside[:3], outside[-3:], outside[:, :3], outside[:, -3:] = False, False, False, False
        border += outside.sum()
        diff = out[t].image.astype(float) - truth.frame(t).astype(float)
        errors.append(np.abs(diff)[outside].ravel())
    assert border > 100  # the test has borders to fill
    assert np.mean(np.concatenate(errors)) < 3.0  # (filled from the current frame: 11 to 13)


@pytest.mark.parametrize(("jitter", "seed"), [(0.7, 0), (1.0, 0), (0.7, 1), (1.0, 1)])
def test_default_output_is_more_stable_than_a_short_panning_input(tmp_path, jitter, seed):
    """Short clips (36 frames) with a steady pan: the default beats the input's score.

    Estimated motion, default options, scored by `evaluate_stabilization` (Liu et al.
    2013 stability). The former default (L1 path, similarity motion) cancels most of
    the pan inside its crop margin; on the near-static path left, the residual wobble
    dominates the low-frequency ratio (below the input's at jitter 0.7 seed 0 and at
    jitter 1 seed 1). The Gaussian path keeps the pan, and its low-pass response can
    only raise the low-frequency share.
    """
    from motion4d.apps import evaluate_stabilization, stabilize_video
    from motion4d.io import VideoWriter

    pan = (0.5, 2.0 if jitter < 1 else 1.5)  # a tilt of 54 to 72 px over the clip
    size = {"height": 120, "width": 160, "num_frames": 36}
    v = make_shaky_video(**size, shift_jitter=jitter, rotation_jitter=0.2, pan=pan, rng=seed)
    src, out = tmp_path / "in.mp4", tmp_path / "out.mp4"
    with VideoWriter(src, fps=30, crf=12) as writer:
        for frame in v:
            writer.write(frame)
    assert stabilize_video(src, out) == v.num_frames
    before = evaluate_stabilization(src, src, stride=6)
    after = evaluate_stabilization(src, out, stride=6)
    assert after.stability > before.stability
    assert after.acceleration_translation < 0.5 * before.acceleration_translation
    # (cropping and distortion are not asserted: at 160 x 120 the metric's SIFT fit of
    # the original-to-output transform finds 5 to 11 inliers and fails on some frames)
