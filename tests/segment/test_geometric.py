"""Two-view geometric kernels of trajectories (Xu et al. 2018 / Chin et al. 2009)."""

import numpy as np
import pytest

from motion4d.segment import misclassification_error, spectral_clustering
from motion4d.segment.geometric import geometric_affinity, knn_sparsify
from motion4d.synth.trajectories import make_multibody_trajectories


@pytest.fixture(scope="module")
def bodies():
    return make_multibody_trajectories(20, (40, 30), noise=1e-3, rng=3)


@pytest.mark.parametrize("model", ["affine", "homography", "fundamental"])
def test_kernel_separates_two_rigid_motions(bodies, model):
    a = geometric_affinity(bodies.tracks, model=model, rng=0)
    assert a.shape == (70, 70) and np.allclose(a, a.T) and np.all(np.diag(a) == 0)
    assert a.min() >= 0 and a.max() <= 1
    same = bodies.labels[:, None] == bodies.labels[None, :]
    off = ~np.eye(70, dtype=bool)
    assert a[same & off].mean() > 3 * a[~same].mean()
    labels, _ = spectral_clustering(knn_sparsify(a, 10), 2, rng=0)
    assert misclassification_error(bodies.labels, labels) <= 0.03


def test_kernel_is_scale_free(bodies):
    w = bodies.tracks.to_measurement_matrix()
    a = geometric_affinity(w, rng=1)
    b = geometric_affinity(250.0 * w + 40.0, rng=1)
    # the same kernel up to rounding-level ties in the residual ranks
    assert np.abs(a - b).max() <= 0.05 and np.abs(a - b).mean() <= 1e-3


def test_knn_sparsify_keeps_each_rows_largest():
    rng = np.random.default_rng(0)
    a = rng.random((12, 12))
    a = a + a.T
    s = knn_sparsify(a, 3)
    assert np.allclose(s, s.T)
    for i in range(12):
        top = np.argsort(-a[i])[:3]
        assert np.allclose(s[i, top], a[i, top])
    assert ((s > 0).sum(axis=1) >= 3).all()


def test_bad_input(bodies):
    w = bodies.tracks.to_measurement_matrix()
    with pytest.raises(ValueError, match="model"):
        geometric_affinity(w, model="fundamental-ish")
    bad = w.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="complete"):
        geometric_affinity(bad)
    with pytest.raises(ValueError, match="gap"):
        geometric_affinity(w, gap=0.0)
