import numpy as np
import pytest

from motion4d.segment.dominant import (
    dense_assignment,
    dominant_motions,
    match_features,
    photometric_residuals,
)
from motion4d.segment.mask_metrics import evaluate_masks
from motion4d.synth import Layer, make_layered_sequence


@pytest.fixture(scope="module")
def big_motion():
    layers = [
        Layer("full", (60, 45), (1, 1), velocity=(-6.0, 2.0), texture_seed=1),
        Layer("rectangle", (45, 45), (25, 22), velocity=(7.0, -1.0), texture_seed=2),
    ]
    return make_layered_sequence(height=90, width=120, num_frames=2, layers=layers, rng=0)


def test_matches_follow_the_large_motion(big_motion):
    src, dst = match_features(big_motion.frames[0], big_motion.frames[1])
    assert len(src) > 50
    # near occlusion boundaries a corner may follow the other layer: both motions count
    err = [np.linalg.norm(dst - src - np.array(v), axis=1) for v in [(-6.0, 2.0), (7.0, -1.0)]]
    good = np.minimum(*err) < 0.5
    assert good.mean() > 0.85


def test_forward_backward_threshold_keeps_a_subset_of_accurate_matches(big_motion):
    f0, f1 = big_motion.frames
    src, dst = match_features(f0, f1)
    tight_src, tight_dst = match_features(f0, f1, max_error=0.02)
    assert src.dtype == dst.dtype == np.float64 and src.shape == dst.shape == (len(src), 2)
    assert 0 < len(tight_src) < len(src)
    # the same corners are detected; a tighter check only drops matches
    assert np.isin(tight_src.view(complex), src.view(complex)).all()
    flow = big_motion.flows[0]
    xi, yi = np.round(tight_src).astype(int).T
    err = np.linalg.norm(tight_dst - tight_src - flow[yi, xi], axis=1)
    assert np.mean(err < 0.5) > 0.97


def test_sequential_ransac_finds_both_motions(big_motion):
    dom = dominant_motions(big_motion.frames[0], big_motion.frames[1], model="translation")
    assert dom and len(dom.motions) >= 2
    shifts = sorted(tuple(np.round(m[:2, 2]).astype(int)) for m in dom.motions[:2])
    assert shifts == [(-6, 2), (7, -1)]
    labels, res = dense_assignment(big_motion.frames[0], big_motion.frames[1], dom.motions[:2])
    assert res.shape == (2, 90, 120)
    # the background strip the rectangle covers in frame 1 is occluded: it goes to either
    assert evaluate_masks(big_motion.masks[0], labels).mean_iou > 0.75


def test_photometric_residual_is_small_for_the_true_motion(big_motion):
    m = np.array([[1.0, 0, -6.0], [0, 1, 2.0], [0, 0, 1]])
    res = photometric_residuals(big_motion.frames[0], big_motion.frames[1], m[None], sigma=0)
    bg = (big_motion.masks[0] == 0) & np.isfinite(res[0])
    assert np.median(res[0][bg]) < 0.01


def test_flat_images_give_a_falsy_result():
    flat = np.full((40, 40), 0.5, np.float32)
    dom = dominant_motions(flat, flat)
    assert not dom and "matches" in dom.message
    with pytest.raises(ValueError, match="model"):
        dominant_motions(flat, flat, model="cubic")
