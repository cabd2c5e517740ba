from pathlib import Path

import numpy as np
import pytest

from motion4d.flow import backward_flow_from_forward
from motion4d.segment.mask_metrics import evaluate_masks, foreground_mask, iou
from motion4d.segment.video import VIDEO_METHODS, segment_video
from motion4d.synth import Layer, make_layered_sequence

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "segmentation"


@pytest.fixture(scope="module")
def seq():
    return make_layered_sequence(height=60, width=80, num_frames=4, rng=0)


def test_registry_default_first():
    assert next(iter(VIDEO_METHODS)) == "graphcut"
    assert {"layers", "dominant", "ncut", "kmeans", "meanshift", "naive"} <= set(VIDEO_METHODS)


def test_default_method_on_ground_truth_flow(seq):
    res = segment_video(seq.frames, flows=seq.flows)
    assert res and res.labels.shape == seq.masks.shape and res.labels.dtype == np.int32
    sc = evaluate_masks(seq.masks, res.labels)
    assert sc.mean_iou > 0.9 and sc.labelled_fraction == 1.0
    assert res.num_layers == 4
    # background (the full layer) is named 0
    assert (res.labels[seq.masks == 0] == 0).mean() > 0.95


def test_graph_cut_beats_its_initialisation(seq):
    layers = segment_video(seq.frames, method="layers", flows=seq.flows, num_layers=4)
    gc = segment_video(seq.frames, method="graphcut", flows=seq.flows, num_layers=4)
    assert (
        evaluate_masks(seq.masks, gc.labels).mean_iou
        > evaluate_masks(seq.masks, layers.labels).mean_iou
    )


def test_multilevel_passes_on_large_frames():
    # frames longer than 480 px: the first MRF pass runs on the coarse grid, the
    # second at full resolution near its boundaries; it must agree with running
    # both passes at full resolution (band=None)
    h, w = 72, 520
    layers = [
        Layer("full", (w / 2, h / 2), (1, 1), velocity=(-2.0, 0.0), texture_seed=4),
        Layer("ellipse", (0.4 * w, 0.5 * h), (40, 20), velocity=(1.5, 0.5), texture_seed=5),
    ]
    seq = make_layered_sequence(height=h, width=w, num_frames=3, layers=layers, rng=0)
    banded = segment_video(seq.frames, flows=seq.flows, num_layers=2)
    full = segment_video(seq.frames, flows=seq.flows, num_layers=2, band=None)
    for res in (banded, full):
        assert evaluate_masks(seq.masks, res.labels).mean_iou > 0.95
    assert (banded.labels == full.labels).mean() > 0.99


def test_background_with_parallax_stays_background():
    # the background is two surfaces moving differently (a far wall and a near
    # floor, as under a panning camera); the one object moves on its own. With
    # two layers asked, both surfaces must end up in the background.
    h, w = 90, 120
    layers = [
        Layer("full", (w / 2, h / 2), (1, 1), velocity=(-3.0, 0.0), texture_seed=1),
        Layer("rectangle", (w / 2, 0.8 * h), (w, 0.2 * h), velocity=(-1.5, 0.0), texture_seed=2),
        Layer("ellipse", (0.5 * w, 0.4 * h), (14, 10), velocity=(1.0, 0.5), texture_seed=3),
    ]
    seq = make_layered_sequence(height=h, width=w, num_frames=4, layers=layers, rng=0)
    res = segment_video(seq.frames, flows=seq.flows, num_layers=2)
    fg = foreground_mask(res.labels)
    assert np.mean([iou(m == 2, f) for m, f in zip(seq.masks, fg, strict=True)]) > 0.85


@pytest.fixture(scope="module")
def one_object():
    """A textured background translating one way, one ellipse moving another (96 x 128)."""
    h, w = 96, 128
    layers = [
        Layer("full", (w / 2, h / 2), (1, 1), velocity=(-1.5, 0.5), texture_seed=1),
        Layer(
            "ellipse", (0.45 * w, 0.5 * h), (0.2 * w, 0.2 * h), velocity=(2.0, 1.0), texture_seed=2
        ),
    ]
    return make_layered_sequence(height=h, width=w, num_frames=3, layers=layers, rng=0)


# Floors per method on `one_object` (measured: kmeans 0.92-1.0, layers-homography
# 0.83-0.89, dominant 0.82, naive 0.64-0.66 per frame): every method finds the mover.
@pytest.mark.parametrize(
    ("method", "floor"),
    [("kmeans", 0.85), ("naive", 0.55), ("dominant", 0.75), ("layers-homography", 0.75)],
)
def test_every_method_finds_the_moving_object(one_object, method, floor):
    seq = one_object
    res = segment_video(seq.frames, method=method, flows=seq.flows, num_layers=2)
    assert res.labels.shape == seq.masks.shape and res.method == method
    assert {0, 1} <= set(np.unique(res.labels)) <= {-1, 0, 1}  # background 0, the object 1
    fg = foreground_mask(res.labels)
    for t in range(len(seq.frames)):
        assert iou(seq.masks[t] == 1, fg[t]) > floor, t


# Known weakness of the default (k-means-initialised) graph cut: on these tiny 4-layer
# frames with the number of layers estimated it loses a small layer that the refinement
# cannot bring back (mean IoU 0.67). The layers-initialised graph cut keeps all four.
_SMALL_FRAME_METHODS = [
    "graphcut-layers",
    pytest.param("graphcut", marks=pytest.mark.xfail(strict=True, reason="loses a small layer")),
]


@pytest.mark.parametrize("method", _SMALL_FRAME_METHODS)
def test_downscaling_with_given_flows(seq, method):
    res = segment_video(seq.frames[:3], flows=seq.flows[:2], max_side=40, method=method)
    assert res.labels.shape == (3, 60, 80) and res.flows.shape == (2, 30, 40, 2)
    assert evaluate_masks(seq.masks[:3], res.labels).mean_iou > 0.85


@pytest.mark.parametrize("method", _SMALL_FRAME_METHODS)
def test_estimated_flow(seq, method):
    res = segment_video(seq.frames[:3], max_side=64, method=method)
    assert res.flows.shape == (2, 48, 64, 2)
    assert evaluate_masks(seq.masks[:3], res.labels).mean_iou > 0.75


def test_backward_flow_of_a_translation():
    flow = np.zeros((10, 12, 2), np.float32)
    flow[..., 0] = 2.0
    back = backward_flow_from_forward(flow)
    np.testing.assert_allclose(back, np.broadcast_to([-2.0, 0.0], back.shape))


def test_bad_input(seq):
    with pytest.raises(ValueError, match="at least 2 frames"):
        segment_video(seq.frames[:1])
    with pytest.raises(ValueError, match="change size"):
        segment_video([seq.frames[0], seq.frames[1][:50]])
    with pytest.raises(ValueError, match="num_layers"):
        segment_video(seq.frames, flows=seq.flows, num_layers=1000)
    with pytest.raises(ValueError, match="flows"):
        segment_video(seq.frames, flows=seq.flows[:, :10])
    with pytest.raises(ValueError, match="unknown video segmentation method"):
        segment_video(seq.frames, method="magic")
    with pytest.raises(ValueError, match="background_layers"):
        segment_video(seq.frames, flows=seq.flows, background_layers=0)


def test_real_sequence_at_benchmark_level():
    if not (DATA / "car-shadow" / "frames").is_dir():
        pytest.skip("DAVIS development sequences not available")
    from motion4d.io import read_image

    names = [f"{i:05d}" for i in range(10, 14)]
    frames = [read_image(DATA / "car-shadow" / "frames" / f"{n}.jpg") for n in names]
    masks = [read_image(DATA / "car-shadow" / "masks" / f"{n}.png") > 0.5 for n in names]
    res = segment_video(frames, num_layers=2, max_side=214)
    js = [iou(m, foreground_mask(lab)) for m, lab in zip(masks, res.labels, strict=True)]
    naive = segment_video(frames, num_layers=2, max_side=214, method="naive")
    js_naive = [iou(m, foreground_mask(lab)) for m, lab in zip(masks, naive.labels, strict=True)]
    # measured: J 0.77-0.81 per frame (mean 0.79; the benchmark's DAVIS mean is 0.70), the
    # naive baseline 0.62: the default reaches the benchmark level in every frame and never
    # falls below the naive baseline (issue 12)
    assert np.mean(js) > 0.7 and min(js) > 0.65
    assert all(j > jn for j, jn in zip(js, js_naive, strict=True))
