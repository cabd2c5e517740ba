import numpy as np
import pytest

from motion4d.segment.mask_metrics import evaluate_masks
from motion4d.segment.sprites import compose_sprites, fit_sprites, layer_transforms
from motion4d.synth import make_layered_sequence


@pytest.fixture(scope="module")
def seq():
    return make_layered_sequence(height=40, width=52, num_frames=4, rng=0)


def test_layer_transforms_match_the_synthetic_poses(seq):
    tr = layer_transforms(seq.masks, seq.flows)
    assert tr.shape == (4, 4, 3, 3)
    for k, layer in enumerate(seq.layers):
        np.testing.assert_allclose(tr[k, 2], layer.pose(2), atol=0.05)


def test_em_lowers_the_reconstruction_error(seq):
    model = fit_sprites(seq.frames, seq.masks, seq.flows, num_iter=3)
    assert model.order[0] == 0 and sorted(model.order) == [0, 1, 2, 3]
    assert model.rmse[-1] < 0.8 * model.rmse[0]
    assert model.rmse[-1] < 0.05
    assert evaluate_masks(seq.masks, model.labels).mean_iou > 0.9
    composed, vis = compose_sprites(
        model.appearances,
        model.masks,
        model.transforms,
        model.order,
        model.margin,
        seq.frames.shape[1:3],
    )
    assert np.sqrt(np.mean((composed - seq.frames) ** 2)) == pytest.approx(model.rmse[-1])
    np.testing.assert_allclose(vis.sum(axis=0), 1.0, atol=1e-4)


def test_bad_labels(seq):
    with pytest.raises(ValueError, match="labels"):
        fit_sprites(seq.frames, seq.masks[:2], seq.flows)


def _two_layers(num_frames=6):
    from motion4d.synth import Layer

    layers = [
        Layer("full", (32, 24), (10, 10), (0.5, 0.0), texture_seed=1),
        Layer("rectangle", (34, 24), (10, 10), (-2.0, 0.0), texture_seed=2),
    ]
    seq = make_layered_sequence(height=48, width=64, num_frames=num_frames, layers=layers, rng=0)
    poses = np.stack([[layer.pose(t) for t in range(num_frames)] for layer in layers])
    return seq, poses


def test_em_fills_background_seen_once_under_a_mislabelled_strip():
    # the rectangle moves left over the background: a strip left of it is background in
    # frame 0 only; labelled as the rectangle there, the background never owns it, and
    # the EM must still give the strip the background's appearance
    seq, poses = _two_layers()
    labels = seq.masks.copy()
    strip = np.zeros(labels.shape[1:], bool)
    strip[16:33, 18:24] = True
    assert (seq.masks[0][strip] == 0).all() and (seq.masks[-1][strip] == 1).all()
    labels[0][strip] = 1
    model = fit_sprites(seq.frames, labels, None, num_iter=3, transforms=poses)
    composed, _ = compose_sprites(
        model.appearances, model.masks, model.transforms, model.order, model.margin, (48, 64)
    )
    err = np.abs(composed[0] - seq.frames[0]).mean(axis=2)
    assert err[strip].mean() < 0.05
    assert model.rmse[-1] < 0.03


def test_canvas_visibility_is_what_the_frames_show():
    from motion4d.segment.sprites import canvas_visibility

    seq, poses = _two_layers()
    model = fit_sprites(seq.frames, seq.masks, None, num_iter=1, transforms=poses)
    masks = (model.masks >= 0.5).astype(np.float32)
    seen = canvas_visibility(masks, model.transforms, model.order, model.margin, (48, 64))
    m = model.margin
    # the background's canvas: the frame-0 area is seen where the rectangle never covers it,
    # the margin beyond the pan is not; the rectangle is seen where its mask is
    assert seen[0, m : m + 48, m + 2 : m + 8].all()
    assert not seen[0, :m, :].any() and not seen[0, :, -8:].any()
    assert not seen[0, m + 16 : m + 32, m + 25 : m + 30].any()  # under the rectangle throughout
    np.testing.assert_array_equal(seen[1], masks[1] > 0)


def test_fit_never_raises_the_reconstruction_error():
    # a segmentation that bleeds 3 px from the front layer onto the background (as motion
    # layers of real video do): the flexible-sprite EM's likelihood rises while the error
    # of its composed video rose with it; the fit must make that error fall step by step
    from scipy.ndimage import binary_dilation

    seq = make_layered_sequence(height=48, width=64, num_frames=6, rng=0)
    labels = seq.masks.copy()
    for t in range(len(labels)):
        labels[t][binary_dilation(labels[t] == 1, iterations=3) & (labels[t] == 0)] = 1
    model = fit_sprites(seq.frames, labels, seq.flows, num_iter=4)
    assert np.all(np.diff(model.rmse) <= 0.0)
    assert len(model.rmse) == 6  # the start, the EM's best iterate, four descent sweeps
    assert model.rmse[-1] < 0.5 * model.rmse[0]
    assert set(np.unique(model.masks)) <= {0.0, 1.0}
    composed, _ = compose_sprites(
        model.appearances, model.masks, model.transforms, model.order, model.margin, (48, 64)
    )
    assert np.sqrt(np.mean((composed - seq.frames) ** 2)) == pytest.approx(model.rmse[-1])
