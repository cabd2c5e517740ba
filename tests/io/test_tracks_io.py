import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motion4d.io import (
    complete_tracks,
    from_hopkins,
    load_hopkins,
    load_tracks,
    save_hopkins,
    save_tracks,
    to_hopkins,
)
from motion4d.types import Tracks


def _tracks(f=4, n=6, seed=0, holes=True):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 100, (f, n, 2)).astype(np.float32)
    vis = np.ones((f, n), bool)
    if holes:
        vis[0, 1] = vis[3, 2] = False
    return Tracks(pts, vis)


def test_npz_round_trip(tmp_path):
    tr = _tracks()
    labels = np.arange(6) % 2
    save_tracks(tmp_path / "t.npz", tr, labels=labels)
    back, lab = load_tracks(tmp_path / "t.npz", return_labels=True)
    np.testing.assert_array_equal(back.visible, tr.visible)
    np.testing.assert_array_equal(back.points, tr.points)
    np.testing.assert_array_equal(lab, labels)
    assert np.isnan(back.points[0, 1]).all()
    assert back.points.dtype == np.float32
    assert [p.name for p in tmp_path.iterdir()] == ["t.npz"]  # no temporary left


def test_measurement_matrix_round_trip():
    tr = _tracks()
    w = tr.to_measurement_matrix()
    assert w.shape == (8, 6)
    assert w[0, 0] == tr.points[0, 0, 0] and w[1, 0] == tr.points[0, 0, 1]
    back = Tracks.from_measurement_matrix(w)
    np.testing.assert_array_equal(back.visible, tr.visible)


def test_hopkins_round_trip(tmp_path):
    tr = _tracks(holes=False)
    labels = np.array([0, 0, 1, 1, 2, 2])
    k = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    data = to_hopkins(tr, labels, K=k, width=640, height=480)
    assert data["x"].shape == (3, 6, 4) and data["y"].shape == (3, 6, 4)
    np.testing.assert_allclose(data["x"][:2, 0, 0], (tr.points[0, 0] - [320, 240]) / 500, 1e-6)
    back, lab = from_hopkins(data)
    np.testing.assert_allclose(back.points, tr.points, atol=1e-4)
    np.testing.assert_array_equal(lab, labels)
    save_hopkins(tmp_path / "seq_truth.mat", tr, labels, K=k)
    back, lab = load_hopkins(tmp_path / "seq_truth.mat")
    np.testing.assert_allclose(back.points, tr.points, atol=1e-4)
    np.testing.assert_array_equal(lab, labels)


def test_hopkins_needs_complete_tracks():
    tr = _tracks()
    with pytest.raises(ValueError, match="visible in every frame"):
        to_hopkins(tr)
    data = to_hopkins(tr, complete_only=True)
    assert data["y"].shape[1] == len(complete_tracks(tr)) == 4


def test_corrupt_and_inconsistent_files(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file at all")
    with pytest.raises(ValueError, match="not a readable tracks file"):
        load_tracks(bad)
    np.savez(tmp_path / "shape.npz", points=np.zeros((3, 4, 2)), visible=np.ones((3, 5), bool))
    with pytest.raises(ValueError, match="'visible' has shape"):
        load_tracks(tmp_path / "shape.npz")
    np.savez(tmp_path / "nopts.npz", visible=np.ones((3, 5), bool))
    with pytest.raises(ValueError, match="no array 'points'"):
        load_tracks(tmp_path / "nopts.npz")
    np.savez(tmp_path / "vis.npz", points=np.zeros((3, 4, 2)), visible=np.ones((3, 4)))
    with pytest.raises(ValueError, match="bool"):
        load_tracks(tmp_path / "vis.npz")
    np.savez(tmp_path / "nan.npz", points=np.full((3, 4, 2), np.nan), visible=np.ones((3, 4), bool))
    with pytest.raises(ValueError, match="finite"):
        load_tracks(tmp_path / "nan.npz")
    with pytest.raises(FileNotFoundError):
        load_tracks(tmp_path / "missing.npz")
    (tmp_path / "bad_truth.mat").write_bytes(b"\x00garbage" * 20)
    with pytest.raises(ValueError, match="MAT"):
        load_hopkins(tmp_path / "bad_truth.mat")
    with pytest.raises(ValueError, match="npz"):
        save_tracks(tmp_path / "t.txt", _tracks())
    with pytest.raises(ValueError, match="labels"):
        save_tracks(tmp_path / "t.npz", _tracks(), labels=np.zeros(3, int))
    assert not (tmp_path / "t.npz").exists()


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.binary(min_size=0, max_size=400))
def test_reader_rejects_random_bytes(tmp_path, data):
    p = tmp_path / "random.npz"
    p.write_bytes(data)
    with pytest.raises(ValueError):
        load_tracks(p)
