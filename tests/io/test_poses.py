import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motion4d.geometry.camera import camera_center
from motion4d.geometry.rotations import matrix_to_quat, so3_exp
from motion4d.io.ply import read_point_ply, write_point_ply
from motion4d.io.poses import read_poses


def test_colmap_text_model(tmp_path):
    r = so3_exp(np.array([0.2, -0.1, 0.3]))
    q = matrix_to_quat(r)
    (tmp_path / "cameras.txt").write_text(
        "# Camera list\n1 SIMPLE_RADIAL 640 480 500 320 240 0.01\n2 PINHOLE 64 48 50 51 32 24\n"
    )
    (tmp_path / "images.txt").write_text(
        "# Image list\n"
        f"1 {q[0]} {q[1]} {q[2]} {q[3]} 1 2 3 1 a/img0.png\n10.0 20.0 -1\n"
        "2 1 0 0 0 0 0 0 2 img1.png\n\n"
    )
    cams = read_poses(tmp_path)
    assert sorted(cams) == ["img0.png", "img1.png"]
    np.testing.assert_allclose(cams["img0.png"].R, r, atol=1e-12)
    np.testing.assert_allclose(cams["img0.png"].t, [1, 2, 3])
    assert cams["img0.png"].K[0, 0] == 500 and cams["img1.png"].K[1, 1] == 51
    assert cams["img1.png"].width == 64


def test_strecha_and_middlebury_formats(tmp_path):
    r_c2w = so3_exp(np.array([0.0, 0.4, 0.1]))
    c = np.array([1.0, -2.0, 3.0])
    rows = ["100 0 50", "0 100 40", "0 0 1", "0 0 0"]
    rows += [" ".join(map(str, row)) for row in r_c2w] + [" ".join(map(str, c)), "100 80"]
    folder = tmp_path / "gt"
    folder.mkdir()
    (folder / "0000.jpg.camera").write_text("\n".join(rows) + "\n")
    cam = read_poses(folder)["0000.jpg"]
    np.testing.assert_allclose(camera_center(cam), c, atol=1e-12)
    assert (cam.width, cam.height) == (100, 80)
    r = so3_exp(np.array([0.3, 0.0, -0.2]))
    vals = " ".join(map(str, [100, 0, 50, 0, 100, 40, 0, 0, 1, *r.ravel(), 0.1, 0.2, 0.3]))
    par = tmp_path / "scene_par.txt"
    par.write_text(f"1\nview1.png {vals}\n")
    cam = read_poses(par)["view1.png"]
    np.testing.assert_allclose(cam.R, r, atol=1e-9)
    np.testing.assert_allclose(cam.t, [0.1, 0.2, 0.3])
    par.write_text(f"2\nview1.png {vals}\n")
    with pytest.raises(ValueError, match="says 2 images"):
        read_poses(par)


def test_real_ground_truth(shared_data):
    strecha = shared_data / "sfm/strecha/Herz-Jesus-P8/gt_dense_cameras"
    temple = shared_data / "sfm/middlebury/templeSparseRing/templeSR_par.txt"
    if not strecha.is_dir() or not temple.is_file():
        pytest.skip("sfm data not available")
    a = read_poses(strecha)
    assert len(a) == 8 and a["0000.jpg"].width == 1024
    b = read_poses(temple)
    assert len(b) == 16 and (b["templeSR0001.png"].width, b["templeSR0001.png"].height) == (
        640,
        480,
    )


def test_bad_pose_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_poses(tmp_path / "missing")
    (tmp_path / "x.txt").write_text("hello")
    with pytest.raises(ValueError, match="unknown camera file format"):
        read_poses(tmp_path / "x.txt")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "a.camera").write_text("1 2 3\n")
    with pytest.raises(ValueError, match="26 numbers"):
        read_poses(bad)


def test_point_ply_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(20, 3))
    rgb = rng.integers(0, 256, (20, 3)).astype(np.uint8)
    write_point_ply(tmp_path / "p.ply", xyz, rgb)
    x2, c2 = read_point_ply(tmp_path / "p.ply")
    np.testing.assert_allclose(x2, xyz, atol=1e-6)
    np.testing.assert_array_equal(c2, rgb)
    with pytest.raises(ValueError, match="finite"):
        write_point_ply(tmp_path / "q.ply", np.full((2, 3), np.nan))
    assert not (tmp_path / "q.ply").exists()


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.binary(max_size=300))
def test_readers_reject_random_bytes(tmp_path, data):
    par = tmp_path / "r_par.txt"
    par.write_bytes(data)
    cam_dir = tmp_path / "cams"
    cam_dir.mkdir(exist_ok=True)
    (cam_dir / "x.jpg.camera").write_bytes(data)
    model = tmp_path / "model"
    model.mkdir(exist_ok=True)
    (model / "cameras.txt").write_bytes(data)
    (model / "images.txt").write_bytes(data)
    for path in (par, cam_dir, model):
        try:
            read_poses(path)
        except ValueError:
            pass
