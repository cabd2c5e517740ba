"""The background rule and the naming of layers (`motion4d.segment.layer_naming`)."""

import numpy as np

from motion4d.segment.layer_naming import (
    background_label,
    border_band,
    layer_counts,
    name_layers,
    select_objects,
)


def test_background_is_the_layer_with_most_border_pixels():
    labels = np.full((10, 12), 5, np.int32)
    labels[2:8, 3:9] = 7  # an inner object
    labels[:, :1] = 3  # a strip on the left border
    assert background_label(labels) == 5
    assert background_label(labels[None].repeat(3, 0)) == 5
    assert background_label(np.full((4, 4), -1)) == -1
    # a tie on the border goes to the larger layer
    tie = np.zeros((6, 6), np.int32)
    tie[:, 3:] = 1
    tie[2:4, 1:3] = 1
    assert background_label(tie) == 1


def test_name_layers_background_zero_then_by_area():
    labels = np.full((1, 10, 12), 9, np.int32)
    labels[0, 2:4, 2:4] = 4  # 4 pixels
    labels[0, 5:9, 5:10] = 2  # 20 pixels
    labels[0, 0, 0] = -1
    named = name_layers(labels)
    assert named[0, 0, 0] == -1 and named[0, 0, 1] == 0
    assert named[0, 6, 6] == 1 and named[0, 3, 3] == 2


def test_border_band_width():
    band = border_band((40, 60), fraction=0.05)
    assert band[:2].all() and band[:, -2:].all() and not band[2:-2, 2:-2].any()


def test_select_objects_keeps_the_independent_mover():
    h, w, t = 40, 50, 2
    flow = np.zeros((t, h, w, 2), np.float32)
    flow[..., 0] = -2.0
    flow[:, 10:20, 10:20] = (3.0, 0.0)  # moves on its own
    flow[:, 25:32, 30:40, 0] = -2.05  # moves like the background
    labels = np.zeros((t, h, w), np.int32)
    labels[:, 10:20, 10:20] = 1
    labels[:, 25:32, 30:40] = 2
    kept = select_objects(labels, flow, 2)
    assert set(np.unique(kept)) == {0, 1}
    assert (kept[:, 10:20, 10:20] == 1).all() and (kept[:, 25:32, 30:40] == 0).all()


def test_layer_counts_per_frame_and_id():
    labels = np.full((2, 3, 4), -1, np.int16)
    labels[0, :, :2] = 0
    labels[0, 0, 3] = 4
    labels[1] = 2
    counts = layer_counts(labels)
    assert counts.shape == (2, 5)
    np.testing.assert_array_equal(counts, [[6, 0, 0, 0, 1], [0, 0, 12, 0, 0]])
    np.testing.assert_array_equal(layer_counts(labels[1]), [[0, 0, 12]])
    assert layer_counts(np.full((2, 3, 3), -1)).shape == (2, 0)
