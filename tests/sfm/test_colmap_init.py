"""The initial-pair relaxation of `motion4d.sfm.colmap` (COLMAP's rule, extended)."""

from types import SimpleNamespace

import pytest

pytest.importorskip("pycolmap")

import motion4d.sfm.colmap as colmap_engine


class FakeModel:
    def __init__(self, reg):
        self.reg = reg

    def num_reg_images(self):
        return self.reg

    def num_points3D(self):
        return 10 * self.reg


def fake_mapper(calls, models_at):
    """A mapper whose largest model depends on the initial-pair thresholds."""

    def run(db, root, out, options):
        m = options.mapper
        calls.append((m.init_min_num_inliers, m.init_min_tri_angle))
        reg = models_at(m.init_min_num_inliers, m.init_min_tri_angle)
        return {0: FakeModel(reg)} if reg else {}

    return run


def options(inliers=100, angle=8.0):
    return SimpleNamespace(
        mapper=SimpleNamespace(init_min_num_inliers=inliers, init_min_tri_angle=angle)
    )


def test_relaxes_inliers_then_angle_until_a_model_holds_half_the_images(tmp_path, monkeypatch):
    calls = []
    # only pairs with >= 25 inliers exist: models grow as the threshold drops
    monkeypatch.setattr(
        colmap_engine.pycolmap,
        "incremental_mapping",
        fake_mapper(calls, lambda n, a: {100: 3, 50: 4}.get(n, 40)),
    )
    best = colmap_engine._incremental(tmp_path, tmp_path, tmp_path / "inc", options(), 60)
    assert calls == [(100, 8.0), (50, 8.0), (50, 4.0), (25, 4.0)]
    assert best.num_reg_images() == 40


def test_no_relaxation_when_the_first_model_holds_half_the_images(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(
        colmap_engine.pycolmap, "incremental_mapping", fake_mapper(calls, lambda n, a: 30)
    )
    best = colmap_engine._incremental(tmp_path, tmp_path, tmp_path / "inc", options(), 60)
    assert calls == [(100, 8.0)] and best.num_reg_images() == 30


def test_keeps_the_largest_model_of_all_attempts(tmp_path, monkeypatch):
    calls = []
    # relaxing makes it worse here (a wrong initial pair): the first model is kept
    monkeypatch.setattr(
        colmap_engine.pycolmap,
        "incremental_mapping",
        fake_mapper(calls, lambda n, a: 20 if n == 100 else (0 if n == 50 else 5)),
    )
    best = colmap_engine._incremental(tmp_path, tmp_path, tmp_path / "inc", options(), 60)
    assert len(calls) == 1 + 2 * colmap_engine.INIT_RELAXATIONS
    assert best.num_reg_images() == 20


def test_calibration_priors_write_the_model_cameras_into_the_database(tmp_path):
    pycolmap = colmap_engine.pycolmap
    db_path = tmp_path / "database.db"
    guess = pycolmap.Camera(model="SIMPLE_RADIAL", width=720, height=416, params=[864, 360, 208, 0])
    db = pycolmap.Database.open(db_path)
    cam_id = db.write_camera(guess)
    db.close()
    fitted = pycolmap.Camera(
        model="SIMPLE_RADIAL", width=720, height=416, params=[684.0, 369.3, 246.3, 0.008]
    )
    colmap_engine._calibration_priors(db_path, SimpleNamespace(cameras={cam_id: fitted}))
    db = pycolmap.Database.open(db_path)
    back = db.read_camera(cam_id)
    db.close()
    assert back.has_prior_focal_length
    assert list(back.params) == pytest.approx([684.0, 369.3, 246.3, 0.008])
