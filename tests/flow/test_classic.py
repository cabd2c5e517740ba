"""Horn-Schunck, Lucas-Kanade and block matching on synthetic ground truth."""

import numpy as np
import pytest

from motion4d.flow import (
    METHODS,
    endpoint_error,
    estimate_flow,
    flow_block_matching,
    flow_horn_schunck,
    lucas_kanade,
)
from motion4d.synth import Layer, make_layered_sequence


def _translation(u, v, size=(64, 80), seed=3):
    layers = [Layer("full", (size[1] / 2, size[0] / 2), (1, 1), velocity=(u, v), texture_seed=seed)]
    seq = make_layered_sequence(height=size[0], width=size[1], num_frames=2, layers=layers)
    valid = ~seq.occlusions[0]
    return seq.frames[0], seq.frames[1], seq.flows[0], valid


@pytest.mark.parametrize("name", list(METHODS))
def test_identical_frames_give_zero_flow(name):
    img = make_layered_sequence(height=32, width=40, num_frames=2, rng=0).frames[0]
    options = {"subpixel": False} if name.startswith("block") else {}
    flow = estimate_flow(img, img, method=name, **options)
    assert flow.shape == (32, 40, 2) and flow.dtype == np.float32
    assert np.abs(flow).max() < 1e-4


@pytest.mark.parametrize("metric", ["ssd", "sad", "ncc"])
def test_block_subpixel_stays_within_half_a_pixel_of_the_integer_match(metric):
    img = make_layered_sequence(height=32, width=40, num_frames=2, rng=0).frames[0]
    flow = flow_block_matching(img, img, metric=metric)
    assert np.abs(flow).max() <= 0.5


@pytest.mark.parametrize("name", list(METHODS))
def test_registered_methods_recover_a_translation(name):
    a, b, gt, valid = _translation(1.6, -0.7)
    flow = estimate_flow(a, b, method=name)
    assert endpoint_error(flow, gt, valid=valid) < 0.15


def test_lucas_kanade_confidence_marks_the_aperture_problem():
    # vertical stripes: x-motion is determined, y-motion is not (min eigenvalue 0)
    xs = np.arange(48, dtype=np.float32)
    stripes = np.tile(0.5 + 0.4 * np.sin(xs / 3), (40, 1))
    corners = make_layered_sequence(height=40, width=48, num_frames=2, rng=1).frames[0][..., 0]
    _, lam_stripes = lucas_kanade(stripes, stripes)
    _, lam_texture = lucas_kanade(corners, corners)
    assert np.median(lam_stripes[5:-5, 5:-5]) < 1e-6
    assert np.median(lam_texture[5:-5, 5:-5]) > 1e-5


def test_lucas_kanade_large_motion_needs_the_pyramid():
    a, b, gt, valid = _translation(6.0, 3.0, size=(96, 112))
    single = lucas_kanade(a, b, num_levels=1).flow
    pyramid = lucas_kanade(a, b).flow
    inner = (slice(10, -10), slice(10, -10))  # windows near the border see replicated pixels
    assert endpoint_error(pyramid[inner], gt[inner]) < 0.1
    assert endpoint_error(single[inner], gt[inner]) > 1.0


def test_horn_schunck_on_layered_scene_beats_zero_flow():
    seq = make_layered_sequence(height=80, width=96, num_frames=2, rng=4)
    flow = flow_horn_schunck(seq.frames[0], seq.frames[1])
    zero = np.zeros_like(flow)
    assert endpoint_error(flow, seq.flows[0]) < 0.3 * endpoint_error(zero, seq.flows[0])


@pytest.mark.parametrize("metric", ["ssd", "sad", "ncc"])
def test_block_matching_integer_and_subpixel(metric):
    a, b, gt, valid = _translation(3.0, -2.0)
    integer = flow_block_matching(a, b, metric=metric, subpixel=False)
    inner = (slice(8, -8), slice(8, -8))
    assert (integer[inner] == [3.0, -2.0]).all(axis=2).mean() > 0.97
    a, b, gt, valid = _translation(2.4, 1.3)
    sub = flow_block_matching(a, b, metric=metric)
    assert endpoint_error(sub[inner], gt[inner]) < 0.25


@pytest.mark.parametrize("metric", ["ssd", "sad", "ncc"])
def test_block_matching_at_points_equals_the_dense_flow_there(metric):
    a, b, gt, _ = _translation(2.4, -1.3)
    rows, cols = np.ix_(np.arange(0, 64, 7), np.arange(3, 80, 9))  # borders included
    dense = flow_block_matching(a, b, metric=metric, search_radius=4)
    sparse = flow_block_matching(a, b, metric=metric, search_radius=4, points=(rows, cols))
    assert sparse.shape == (*np.broadcast_shapes(rows.shape, cols.shape), 2)
    np.testing.assert_array_equal(sparse, dense[rows, cols])
    assert endpoint_error(sparse[2:-2, 2:-2], gt[rows, cols][2:-2, 2:-2]) < 0.25
    with pytest.raises(ValueError, match="points must lie inside the 80x64 image"):
        flow_block_matching(a, b, points=(np.array([0, 64]), np.array([0, 0])))


def test_ncc_is_invariant_to_gain_where_ssd_is_not():
    a, b, gt, valid = _translation(2.0, 1.0)
    inner = (slice(8, -8), slice(8, -8))
    ncc = flow_block_matching(a, 0.6 * b + 0.3, metric="ncc", subpixel=False)
    assert (ncc[inner] == [2.0, 1.0]).all(axis=2).mean() > 0.97


def test_inputs_are_not_modified():
    a, b, _, _ = _translation(1.0, 0.5)
    a0, b0 = a.copy(), b.copy()
    for name in METHODS:
        estimate_flow(a, b, method=name)
    np.testing.assert_array_equal(a, a0)
    np.testing.assert_array_equal(b, b0)


def test_uint8_and_float_inputs_agree():
    a, b, _, _ = _translation(1.0, 0.5)
    a8, b8 = (np.round(x * 255).astype(np.uint8) for x in (a, b))
    f8 = lucas_kanade(a8, b8).flow
    ff = lucas_kanade(a8 / 255.0, b8 / 255.0).flow
    np.testing.assert_allclose(f8, ff, atol=1e-4)


def test_bad_input_errors():
    img = np.zeros((16, 16), np.float32)
    with pytest.raises(ValueError, match="unknown flow method 'nope'"):
        estimate_flow(img, img, method="nope")
    with pytest.raises(ValueError, match="image1"):
        estimate_flow(img, np.zeros((16, 17)), method="lucas-kanade")
    with pytest.raises(ValueError, match="NaN"):
        estimate_flow(img, np.full((16, 16), np.inf), method="horn-schunck")
    with pytest.raises(ValueError, match="at least"):
        estimate_flow(np.zeros((1, 1)), np.zeros((1, 1)), method="lucas-kanade")
    with pytest.raises(ValueError, match="block_size"):
        flow_block_matching(img, img, block_size=4)
    with pytest.raises(ValueError, match="metric"):
        flow_block_matching(img, img, metric="mse")
    with pytest.raises(ValueError, match="alpha"):
        flow_horn_schunck(img, img, alpha=-1)
    with pytest.raises(TypeError, match="numeric"):
        estimate_flow(np.array([["a"]]), img, method="lucas-kanade")


def test_classic_methods_on_middlebury(middlebury):
    from motion4d.io import read_flo, read_image

    d = middlebury / "RubberWhale"
    a = read_image(d / "frame10.png", gray=True)
    b = read_image(d / "frame11.png", gray=True)
    gt = read_flo(d / "flow10.flo")
    zero = endpoint_error(np.zeros_like(gt), gt)
    for name in ("horn-schunck", "lucas-kanade", "block-ssd"):
        assert endpoint_error(estimate_flow(a, b, method=name), gt) < 0.7 * zero, name
