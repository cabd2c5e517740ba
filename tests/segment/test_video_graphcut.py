"""One test per step of the default dense pipeline (`motion4d.segment.video_graphcut`)."""

import numpy as np
import pytest

from motion4d.segment.graphcut import alpha_expansion, grabcut_weights
from motion4d.segment.video_graphcut import (
    grabcut_pass,
    graphcut_labels,
    group_layers,
    kmeans_video_layers,
    layer_motion_cost,
    link_clusters,
    merge_similar_layers,
    near_boundaries,
)
from motion4d.synth import make_layered_sequence


def _two_motions(h=40, w=50, t=2):
    """Background translating left, a square translating right-down."""
    flow = np.zeros((t, h, w, 2), np.float32)
    flow[..., 0] = -2.0
    flow[:, 10:25, 15:35] = (3.0, 1.0)
    truth = np.zeros((h, w), np.int32)
    truth[10:25, 15:35] = 1
    return flow, truth


def test_kmeans_video_layers_background_zero_and_ids_kept():
    flow, truth = _two_motions(t=3)
    layers = kmeans_video_layers(flow, 2, np.random.default_rng(0))
    assert layers.shape == (3, 40, 50)
    for t in range(3):  # the border-touching motion is 0 in every frame, ids kept
        np.testing.assert_array_equal(layers[t], truth)


def test_link_clusters_continues_layers_and_starts_new_ones():
    ref = np.zeros((20, 20), np.int32)
    ref[:, 10:] = 5  # the previous frame: layers 0 (left) and 5 (right)
    lab = np.zeros((20, 20), np.int32)
    lab[:, 6:10] = 1  # k-means split the left layer in two pieces
    lab[:, 10:] = 2
    lab[:3, 14:18] = 3  # a new region inside layer 5, too small to hold most of it
    out, next_id = link_clusters(lab, ref, 6)
    # one to one: the larger piece keeps 0, the other piece and the new region get new ids
    assert (out[:, :6] == 0).all() and (out[3:, 10:] == 5).all()
    assert {int(out[0, 7]), int(out[0, 15])} == {6, 7} and next_id == 8
    # a layer absent from the reference comes back where it was last seen
    last = np.zeros((20, 20), bool)
    last[:3, 13:19] = True
    out, next_id = link_clusters(lab, ref, 6, dormant={3: last})
    assert (out[:3, 14:18] == 3).all() and next_id == 7


def test_an_object_keeps_its_layer_through_a_frame_where_it_slows_down():
    # issue 12 (identities swapped on cup.mp4): a square moving 2 px per frame slows to
    # 0.8 px for one frame, before a static wall whose flow is noise plus a blob of flow
    # leaking into it in a new place every frame; k-means over-segments into 5 clusters
    h, w, nt = 48, 64, 8
    speed = [2.0, 2.0, 2.0, 0.8, 2.0, 2.0, 2.0, 2.0]
    rng = np.random.default_rng(0)
    flow = rng.normal(0.0, 0.1, (nt, h, w, 2)).astype(np.float32)
    ys, xs = np.mgrid[0:h, 0:w]
    truth = np.zeros((nt, h, w), bool)
    x = 8.0
    for t in range(nt):
        cy, cx = rng.uniform(5, 14), rng.uniform(5, w - 5)
        bump = 1.5 * np.exp(-((ys - cy) ** 2 + (xs - cx) ** 2) / (2 * 5.0**2))
        flow[t, ..., 0] += bump
        flow[t, ..., 1] -= bump
        x0 = round(x)
        truth[t, 24:36, x0 : x0 + 12] = True
        flow[t][truth[t]] = (speed[t], 0.0)
        x += speed[t]
    layers = kmeans_video_layers(flow, 5, np.random.default_rng(0))
    ids = [np.bincount(layers[t][truth[t]]).argmax() for t in range(nt)]
    assert len(set(ids)) == 1 and ids[0] != 0
    for t in range(nt):
        assert (layers[t][truth[t]] == ids[0]).mean() > 0.9
        # the wall keeps id 0 (a permutation of 5 cluster ids per frame kept 30-55 %)
        assert (layers[t][~truth[t]] == 0).mean() > 0.9


def test_merge_joins_pieces_of_one_motion_only():
    h, w = 60, 80
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    flow = np.stack([1.0 + 0.02 * xs, -0.5 + 0.01 * ys], axis=-1)  # one affine motion
    flow[20:40, 30:60] = (3.0, 1.0)  # a second motion
    labels = np.where(xs < 25, 0, np.where(ys < 30, 1, 2)).astype(np.int32)
    labels[20:40, 30:60] = 3
    video = np.stack([labels, labels])
    merged = merge_similar_layers(video, np.stack([flow, flow]))
    # pieces 0, 1, 2 of the affine field become one layer; the other motion stays apart
    assert len(np.unique(merged[0][labels != 3])) == 1
    assert np.all(merged[0][labels == 3] == merged[0][20, 30])
    assert merged[0][20, 30] != merged[0][0, 0]


def test_group_layers_sends_camera_layers_to_the_background():
    flow, truth = _two_motions(t=2)
    flow[:, 30:, :, 0] = -2.5  # a second background surface (parallax), touching the border
    layers = np.where(truth == 1, 2, 0)[None].repeat(2, 0).astype(np.int32)
    layers[:, 30:] = 1
    group = group_layers(layers, flow, 2)
    np.testing.assert_array_equal(group, [0, 0, 1])


def test_layer_motion_cost_prefers_the_true_layer():
    flow, truth = _two_motions()
    cost = layer_motion_cost(flow[0], truth, np.array([True, False]), min_sigma=0.25, max_cost=10.0)
    assert cost.shape == (2, 40, 50) and (cost >= 0).all() and cost.min(axis=0).max() == 0
    np.testing.assert_array_equal(np.argmin(cost, axis=0), truth)
    # a layer too small to fit a motion costs max_cost everywhere, before the shift
    tiny = np.zeros_like(truth)
    tiny[0, 0] = 1
    cost = layer_motion_cost(flow[0], tiny, np.array([True, False]), min_sigma=0.25, max_cost=10.0)
    assert np.all(cost[0] == 0)


def test_band_around_label_boundaries():
    labels = np.zeros((20, 30), np.int32)
    labels[:, 15:] = 1
    band = near_boundaries(labels, 3)
    cols = np.flatnonzero(band.any(axis=0))
    assert cols.min() == 11 and cols.max() == 18 and band.all(axis=0)[cols].all()
    assert not near_boundaries(np.zeros((5, 5), np.int32), 3).any()


def test_alpha_expansion_with_an_empty_band_keeps_the_labels():
    # issue 12: a banded pass on a frame without label boundaries has no free pixel
    rng = np.random.default_rng(0)
    img = rng.random((20, 20, 3)).astype(np.float32)
    labels = np.zeros((20, 20), np.int32)
    for k in (2, 3):
        cost = rng.random((k, 20, 20))
        res = alpha_expansion(
            cost, grabcut_weights(img), labels=labels, free=np.zeros((20, 20), bool)
        )
        np.testing.assert_array_equal(res.labels, labels)
        assert res.energy == pytest.approx(cost[0].sum())


def test_grabcut_pass_on_a_frame_without_boundaries():
    # issue 12 ("Iteration of zero-sized operands is not enabled" on real DAVIS clips): in
    # a banded pass, a frame whose labels hold one group has an empty band
    seq = make_layered_sequence(height=40, width=50, num_frames=3, rng=0)
    frames = np.stack(seq.frames).astype(np.float32)
    motion = np.concatenate([seq.flows, seq.flows[-1:]], axis=0)
    seg = (seq.masks > 0).astype(np.int32)
    seg[1] = 0  # no boundary in frame 1: nothing to relabel there
    sub = seg.copy()
    out, out_sub, changed = grabcut_pass(
        frames,
        motion,
        seq.flows,
        seg.copy(),  # relabelled in place
        sub,
        group=np.array([0, 1]),
        num_groups=2,
        band=4,
        rng=np.random.default_rng(0),
        smoothness=50.0,
        color_weight=1.0,
        temporal_weight=1.0,
        min_sigma=0.25,
        max_cost=10.0,
        max_cycles=1,
    )
    np.testing.assert_array_equal(out[1], 0)
    # far from the boundaries nothing moves; the other frames keep most of their labels
    assert (out[0] == seg[0]).mean() > 0.9 and out_sub is sub
    assert changed == pytest.approx((out != seg).mean())


def test_graphcut_labels_on_ground_truth_flow():
    seq = make_layered_sequence(height=60, width=80, num_frames=3, rng=0)
    frames = np.stack(seq.frames).astype(np.float32)
    motion = np.concatenate([seq.flows, -seq.flows[-1:]], axis=0)
    labels = graphcut_labels(frames, seq.flows, motion, num_layers=4, rng=np.random.default_rng(0))
    assert labels.shape == (3, 60, 80) and len(np.unique(labels)) == 4
    # each true layer is one label
    for k in range(4):
        values, counts = np.unique(labels[seq.masks == k], return_counts=True)
        assert counts.max() / counts.sum() > 0.9


@pytest.fixture(scope="module")
def demo_scene_flows(tmp_path_factory):
    """The demo's scene (4 layers, 3 frames of 224 x 160) read back from its MP4, its flow."""
    from motion4d.flow.video_flows import estimate_video_flows
    from motion4d.io import VideoWriter
    from motion4d.io.video import read_frames

    seq = make_layered_sequence(height=160, width=224, num_frames=3, noise=0.005, rng=0)
    path = tmp_path_factory.mktemp("demo") / "input.mp4"
    with VideoWriter(path, fps=10) as writer:
        for frame in seq.frames:
            writer.write(frame)
    frames = np.stack(list(read_frames(str(path))))
    return frames, seq.masks, estimate_video_flows(frames, max_side=320)


@pytest.mark.slow
@pytest.mark.xfail(
    strict=False,  # the outcome depends on the flow's last bits, so on the CPU: not strict
    reason="known fragility (issue 12): an object of the demo scene is split or lost by "
    "k-means / merge_similar_layers at its threshold's edge",
)
def test_default_segmentation_is_stable_under_tiny_flow_perturbations(demo_scene_flows):
    """0.01 px of noise on an estimated flow (float-order changes of the flow kernels move
    it by that much) must not change the layers: neither lose nor split an object."""
    from motion4d.segment.mask_metrics import evaluate_masks
    from motion4d.segment.video import segment_video

    frames, masks, flows = demo_scene_flows
    ref = segment_video(frames, num_layers=4, flows=flows).labels
    assert evaluate_masks(masks, ref).mean_iou >= 0.95
    for seed in range(3):
        noise = np.random.default_rng(seed).normal(0.0, 0.01, flows.shape)
        labels = segment_video(frames, num_layers=4, flows=flows + noise).labels
        assert len(np.unique(labels)) == 4
        assert evaluate_masks(masks, labels).mean_iou >= 0.95
        assert evaluate_masks(ref, labels).mean_iou >= 0.95
