"""The initial-pair relaxation and the model choice of `motion4d.sfm.colmap`."""

from types import SimpleNamespace

import numpy as np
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


def _result(num_images: int, num_points: int, rmse: float):
    from motion4d.sfm._common import SfMResult
    from motion4d.types import Camera

    cam = Camera(np.eye(3), np.eye(3), np.zeros(3), 64, 48)
    names = tuple(f"{i}.png" for i in range(num_images))
    return SfMResult(
        {n: cam for n in names}, np.zeros((num_points, 3)), None, names, rmse, "colmap-x"
    )


def test_a_model_with_too_few_points_loses_to_one_that_holds_its_poses():
    # a 36-frame handheld clip once gave 5 images and 1 point from one initial pair
    few, enough = _result(5, 1, 0.1), _result(5, colmap_engine.MIN_MODEL_POINTS, 0.5)
    assert colmap_engine._choose({"a": few, "b": enough}) is enough
    # even against a model that registers more images
    assert colmap_engine._choose({"a": _result(8, 3, 0.2), "b": enough}) is enough
    # among sound models the most registered wins, then the lower RMSE
    more = _result(6, 40, 0.9)
    assert colmap_engine._choose({"a": enough, "b": more}) is more
    assert colmap_engine._choose({"a": enough, "b": _result(5, 80, 0.3)}).reprojection_rmse == 0.3


def test_a_degenerate_model_alone_is_not_a_success():
    res = colmap_engine._choose({"a": _result(5, 1, 0.1)})
    assert not res and "degenerate reconstruction: 1 3D points for 5 images" in res.message
