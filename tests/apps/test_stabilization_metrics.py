"""Stabilization metrics: exact pieces and a round trip through video files."""

from __future__ import annotations

import numpy as np
import pytest

from motion4d.apps import (
    border_mask,
    evaluate_stabilization,
    largest_valid_rectangle,
    low_frequency_ratio,
    path_acceleration,
)
from motion4d.io import VideoWriter
from motion4d.synth import make_shaky_video


def _brute_rectangle(valid):
    h, w = valid.shape
    best = 0
    for y0 in range(h):
        for y1 in range(y0 + 1, h + 1):
            for x0 in range(w):
                for x1 in range(x0 + 1, w + 1):
                    if valid[y0:y1, x0:x1].all():
                        best = max(best, (y1 - y0) * (x1 - x0))
    return best


def test_largest_rectangle_matches_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(20):
        valid = rng.random((5, 6)) < 0.75
        assert largest_valid_rectangle(valid) == _brute_rectangle(valid)
    assert largest_valid_rectangle(np.ones((30, 40), bool)) == 1200


def test_low_frequency_ratio():
    t = np.arange(200)
    assert low_frequency_ratio(np.sin(2 * np.pi * 2 * t / 200)) > 0.999
    noise = np.random.default_rng(1).normal(size=200)
    assert low_frequency_ratio(noise) < 0.15
    assert low_frequency_ratio(np.full(50, 3.0)) == 1.0
    # the band ends below Nyquist for an even length (DC deleted, first half kept)
    n = 40
    low = np.sin(2 * np.pi * 3 * np.arange(n) / n)
    assert low_frequency_ratio(low + (-1.0) ** np.arange(n)) == pytest.approx(1.0)
    # a constant pan is not 1: the DFT sees the jump of its periodic extension
    ramp = np.arange(35.0)
    spec = np.abs(np.fft.fft(ramp)) ** 2
    assert low_frequency_ratio(ramp) == pytest.approx(spec[1:6].sum() / spec[1:18].sum())
    assert low_frequency_ratio(3.0 * ramp) == pytest.approx(low_frequency_ratio(ramp))


def test_path_acceleration():
    t = np.arange(30.0)
    pan = np.stack([2.0 * t, -0.5 * t], axis=1)
    assert path_acceleration(pan) == pytest.approx(0.0, abs=1e-12)
    jitter = 0.25 * (-1.0) ** t
    # second differences of a (-1)^t a are 4 a (-1)^t
    assert path_acceleration(pan + jitter[:, None] * [1.0, 0.0]) == pytest.approx(1.0)
    assert path_acceleration(t**2) == pytest.approx(2.0)
    assert np.isnan(path_acceleration(t[:2]))


def test_border_mask_only_counts_edge_connected_black():
    frame = np.full((40, 50, 3), 100, np.uint8)
    frame[:, :5] = 0  # a border
    frame[15:25, 20:30] = 0  # a dark object inside
    mask = border_mask(frame)
    assert mask[:, :5].all() and not mask[15:25, 20:30].any() and mask.sum() == 200


def test_evaluate_identity_and_shaky(tmp_path):
    video = make_shaky_video(height=144, width=192, num_frames=12, shift_jitter=2.0, rng=2)
    src = tmp_path / "in.mp4"
    with VideoWriter(src, crf=10) as w:
        for f in video:
            w.write(f)
    m = evaluate_stabilization(src, src, stride=4)
    assert m.num_frames == 12
    assert m.cropping_scale == pytest.approx(1.0, abs=0.01)
    assert m.cropping_area == pytest.approx(1.0, abs=0.02)
    assert m.distortion > 0.98
    # a zoomed copy with a black border: both cropping ratios see it
    import cv2

    zoomed = tmp_path / "zoom.mp4"
    with VideoWriter(zoomed, crf=10) as w:
        for f in video:
            g = cv2.resize(f, None, fx=1.25, fy=1.25)[18:162, 24:216].copy()
            g[:, :10] = 0
            w.write(g)
    z = evaluate_stabilization(src, zoomed, stride=4)
    assert z.cropping_scale == pytest.approx(0.8, abs=0.02)
    assert z.cropping_area == pytest.approx(0.8**2 * (182 / 192), abs=0.03)
    short = tmp_path / "short.mp4"
    with VideoWriter(short) as w:
        for t in range(5):
            w.write(video.frame(t))
    with pytest.raises(ValueError, match="more frames"):
        evaluate_stabilization(src, short)


def test_acceleration_separates_jitter_from_a_smooth_path(tmp_path):
    """The rendering along the jitter-free cameras has a far smaller path acceleration."""
    import dataclasses

    video = make_shaky_video(height=144, width=192, num_frames=24, shift_jitter=3.0, rng=4)
    smooth = dataclasses.replace(video, cameras=video.smooth_cameras)
    paths = {}
    for name, v in (("shaky", video), ("smooth", smooth)):
        paths[name] = tmp_path / f"{name}.mp4"
        with VideoWriter(paths[name], crf=10) as w:
            for f in v:
                w.write(f)
    shaky = evaluate_stabilization(paths["shaky"], paths["shaky"], stride=8)
    calm = evaluate_stabilization(paths["shaky"], paths["smooth"], stride=8)
    assert shaky.acceleration_translation > 2.0
    assert calm.acceleration_translation < 0.25 * shaky.acceleration_translation
    assert calm.acceleration_rotation < shaky.acceleration_rotation
