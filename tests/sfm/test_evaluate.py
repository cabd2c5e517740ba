import numpy as np
import pytest

pytest.importorskip("pycolmap")

from motion4d.geometry.camera import look_at
from motion4d.geometry.rotations import so3_exp
from motion4d.sfm import align_similarity, evaluate_poses, pose_auc, relative_pose_errors
from motion4d.types import Camera

K = np.array([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]])


def ring(n=6, radius=4.0):
    cams = {}
    for i in range(n):
        a = 2 * np.pi * i / n
        pose = look_at(
            np.array([radius * np.cos(a), radius * np.sin(a), 1.0 + 0.2 * i]), np.zeros(3)
        )
        cams[f"{i:02d}.png"] = Camera(K, pose.R, pose.t, 100, 80)
    return cams


def transformed(cams, s, rot, t):
    """The same cameras in another world frame X' = s rot X + t."""
    out = {}
    for n, c in cams.items():
        r = c.R @ rot.T
        out[n] = Camera(c.K, r, s * c.t - r @ t, c.width, c.height)
    return out


def test_identical_and_similarity_transformed_poses_are_perfect():
    gt = ring()
    rot = so3_exp(np.array([0.3, -0.2, 0.5]))
    pred = transformed(gt, 2.5, rot, np.array([1.0, -2.0, 0.5]))
    for p in (gt, pred):
        err = evaluate_poses(p, gt)
        assert all(v == pytest.approx(100.0) for v in err.auc.values())
        assert err.ate < 1e-9
        assert err.num_registered == 6
    assert evaluate_poses(pred, gt).scale == pytest.approx(1 / 2.5)


def test_unregistered_images_count_as_180_degrees():
    gt = ring(4)
    pred = {n: c for n, c in gt.items() if n != "03.png"}
    errors, rot, trans = relative_pose_errors(pred, gt)
    assert errors.size == 12 and rot.size == 6
    assert (errors == 180.0).sum() == 6
    err = evaluate_poses(pred, gt)
    assert err.auc[1.0] == pytest.approx(50.0)
    assert err.num_registered == 3


def test_rotation_error_is_measured_in_degrees():
    gt = ring(3)
    pred = dict(gt)
    c = gt["01.png"]
    pred["01.png"] = Camera(c.K, so3_exp(np.array([0, 0, np.radians(2.0)])) @ c.R, c.t, 100, 80)
    _, rot, _ = relative_pose_errors(pred, gt)
    assert np.sort(rot)[-1] == pytest.approx(2.0, abs=1e-6)


def test_pose_auc_of_known_errors():
    # one error of 0.5 deg: recall 0 -> 1 over [0, 0.5], then 1 up to 1 deg: area 0.75
    assert pose_auc(np.array([0.5]), [1.0])[1.0] == pytest.approx(75.0)
    assert pose_auc(np.array([180.0, 180.0]), [5.0])[5.0] == 0.0
    with pytest.raises(ValueError, match="at least one"):
        pose_auc(np.zeros(0))


def test_align_similarity_recovers_the_transform():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(10, 3))
    rot = so3_exp(np.array([0.1, 0.7, -0.4]))
    y = 0.3 * x @ rot.T + np.array([1.0, 2.0, 3.0])
    s, r, t = align_similarity(x, y)
    assert s == pytest.approx(0.3)
    np.testing.assert_allclose(r, rot, atol=1e-10)
    np.testing.assert_allclose(t, [1, 2, 3], atol=1e-10)


def test_evaluate_needs_two_ground_truth_images():
    with pytest.raises(ValueError, match="at least 2"):
        evaluate_poses({}, dict(list(ring(2).items())[:1]))
