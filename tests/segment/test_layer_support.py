"""Layer identities persist over a video; static regions and flickers are not moving layers."""

import numpy as np
import pytest

from motion4d.segment.layer_support import background_motion, prune_layers, static_regions
from motion4d.segment.video import segment_video
from motion4d.synth import Layer, make_layered_sequence

H, W, T = 72, 96, 10


@pytest.fixture(scope="module")
def static_camera():
    """A static textured background, one textured disc moving for T frames."""
    layers = [
        Layer("full", (W / 2, H / 2), (1, 1), velocity=(0.0, 0.0), texture_seed=7),
        Layer("ellipse", (0.3 * W, 0.55 * H), (13, 11), velocity=(2.0, -0.6), texture_seed=8),
    ]
    return make_layered_sequence(height=H, width=W, num_frames=T, layers=layers, rng=0)


def test_a_moving_object_keeps_one_label_in_every_frame(static_camera):
    seq = static_camera
    res = segment_video(seq.frames, flows=seq.flows)
    assert res.num_layers == 2
    obj = seq.masks == 1
    ids = []
    for t in range(T):
        values, counts = np.unique(res.labels[t][obj[t]], return_counts=True)
        ids.append(int(values[np.argmax(counts)]))
        assert counts.max() / obj[t].sum() > 0.9
    assert set(ids) == {1}
    assert (res.labels[~obj] == 0).mean() > 0.98


def _with_leaked_flow(seq):
    """A plain static patch on the wall whose flow says it moves (flow leaking into it)."""
    frames = seq.frames.copy()
    flows = seq.flows.copy()
    patch = (slice(6, 30), slice(56, 90))  # away from the disc's path
    # a plain surface: one grey with a little fixed sensor noise, the same in every frame
    noise = np.random.default_rng(3).normal(0.0, 0.01, (24, 34, 1))
    frames[:, patch[0], patch[1]] = (0.6 + noise).astype(frames.dtype)
    flows[:, patch[0], patch[1]] = (1.5, 1.0)
    mask = np.zeros((H, W), bool)
    mask[patch] = True
    return frames, flows, mask


def test_a_static_patch_with_spurious_flow_is_background(static_camera):
    frames, flows, patch = _with_leaked_flow(static_camera)
    obj = static_camera.masks == 1
    # without the photometric test the patch is a moving layer: the test can fail
    plain = segment_video(frames, flows=flows, static_test=False)
    assert (plain.labels[:, patch] > 0).mean() > 0.5
    res = segment_video(frames, flows=flows)
    assert (res.labels[:, patch] == 0).mean() > 0.98
    assert (res.labels[obj] > 0).mean() > 0.9
    assert res.num_layers == 2


def test_a_static_textured_patch_with_spurious_flow_is_never_moving(static_camera):
    # issue 12 (a wall blob labelled moving on cup.mp4): the flow says a textured patch of
    # the static background moves; the images say it does not, in every frame
    seq = static_camera
    flows = seq.flows.copy()
    patch = (slice(4, 28), slice(58, 92))  # textured background, away from the disc
    flows[:, patch[0], patch[1]] = (1.2, -0.8)
    # the photometric test on the patch labelled moving: static in every frame
    motion = np.concatenate([flows, -flows[-1:]], axis=0)
    labels = (seq.masks == 1).astype(np.int32)
    labels[:, patch[0], patch[1]] = 2
    static = static_regions(seq.frames, labels, motion)
    assert static[:, patch[0], patch[1]].all() and not static[labels == 1].any()
    res = segment_video(seq.frames, flows=flows)
    for t in range(T):
        assert (res.labels[t, patch[0], patch[1]] == 0).mean() > 0.98
    assert (res.labels[seq.masks == 1] > 0).mean() > 0.9


def test_static_regions_keeps_moving_and_drops_static(static_camera):
    frames, flows, patch = _with_leaked_flow(static_camera)
    motion = np.concatenate([flows, -flows[-1:]], axis=0)
    labels = np.zeros((T, H, W), np.int32)
    labels[static_camera.masks == 1] = 1
    labels[:, patch] = 2
    static = static_regions(frames, labels, motion)
    assert static[:, patch].all()
    assert not static[labels == 1].any()
    assert not static[labels == 0].any()


def test_background_motion_is_robust_to_a_minority_of_outliers():
    ys, xs = np.mgrid[0:60, 0:80].astype(np.float32)
    flow = np.stack([0.02 * xs + 1.0, np.full_like(ys, -0.5)], axis=-1)
    flow[10:30, 10:30] = (5.0, 5.0)
    bg = np.ones((60, 80), bool)
    model = background_motion(flow, bg)
    pred = np.array([model @ [40.0, 50.0, 1.0]])
    pred = pred[0, :2] / pred[0, 2] - (40.0, 50.0)
    assert np.allclose(pred, flow[50, 40], atol=1e-3)


def test_prune_layers_absorbs_flickers_and_keeps_persistent_layers():
    labels = np.zeros((5, 40, 40), np.int32)
    labels[:, 5:20, 5:20] = 1  # persistent
    labels[2, 25:35, 25:35] = 2  # one frame only: a flicker
    labels[2, 28:31, 28:31] = 3  # inside the flicker
    labels[:, 0, 39] = 4  # one pixel in every frame: below min_area
    out = prune_layers(labels, min_frames=3, min_area=0.002)
    assert (out[:, 5:20, 5:20] == 1).all()
    assert set(np.unique(out)) == {0, 1}
    # pixels of a pruned layer go to the layer around them
    assert (out[2, 25:35, 25:35] == 0).all()
    with pytest.raises(ValueError, match="min_frames"):
        prune_layers(labels, min_frames=0)
    with pytest.raises(ValueError, match="labels"):
        prune_layers(labels[0])
