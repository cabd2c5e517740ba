import json

import numpy as np
import pytest

from motion4d.geometry.camera import project
from motion4d.io.scene import (
    find_transforms,
    load_split_images,
    read_transforms,
    scene_folders,
)
from motion4d.synth.dynamic_scene import make_dynamic_scene, write_dynamic_scene


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("scene") / "s"
    sc = make_dynamic_scene("rigid", views=2, frames=3, size=24, samples=1)
    write_dynamic_scene(root, sc)
    return root, sc


def test_round_trip_cameras_times_images(scene_dir):
    root, sc = scene_dir
    split = read_transforms(find_transforms(root, "train"))
    assert (split.width, split.height) == (24, 24)
    assert len(split.frames) == len(sc.train)
    for got, want in zip(split.frames, sc.train, strict=True):
        np.testing.assert_allclose(got.camera.R, want.camera.R, atol=1e-12)
        np.testing.assert_allclose(got.camera.t, want.camera.t, atol=1e-12)
        np.testing.assert_allclose(got.camera.K, want.camera.K, atol=1e-9)
        assert got.time == want.time
        assert got.depth_path.is_file()
    images = load_split_images(split)
    np.testing.assert_allclose(images[0], sc.train[0].image, atol=1 / 255)
    np.testing.assert_array_equal(np.load(split.frames[0].depth_path), sc.train[0].depth)
    tracks = np.load(root / "tracks3d.npz")
    assert tracks["points"].shape == sc.track_points.shape
    np.testing.assert_array_equal(tracks["times"], [0.0, 0.5, 1.0])
    test = read_transforms(root / "transforms_test.json")
    assert len(test.frames) == len(sc.test)


def test_opengl_convention_matches_dnerf(scene_dir):
    # in the file, the camera looks along -z of transform_matrix (OpenGL): the scene
    # centre lies in front, i.e. at negative camera z in those axes
    root, _ = scene_dir
    data = json.loads((root / "transforms_train.json").read_text())
    c2w = np.array(data["frames"][0]["transform_matrix"])
    target = np.array([0.0, 0.0, 0.35, 1.0])
    cam = np.linalg.inv(c2w) @ target
    assert cam[2] < 0
    split = read_transforms(root / "transforms_train.json")
    uv, depth = project(split.frames[0].camera, target[None, :3])
    assert depth[0] > 0 and np.allclose(uv[0], 12.0, atol=0.5)


def _write(tmp_path, data, name="transforms_train.json"):
    p = tmp_path / name
    p.write_text(json.dumps(data))
    return p


def _base(tmp_path):
    (tmp_path / "a.png").write_bytes(b"")
    return {
        "camera_angle_x": 0.8,
        "w": 8,
        "h": 6,
        "frames": [{"file_path": "./a", "time": 0.5, "transform_matrix": np.eye(4).tolist()}],
    }


def test_bad_transforms(tmp_path):
    d = _base(tmp_path)
    del d["frames"][0]["transform_matrix"]
    with pytest.raises(ValueError, match="transform_matrix"):
        read_transforms(_write(tmp_path, d))
    d = _base(tmp_path)
    d["frames"][0]["transform_matrix"] = np.diag([1.0, 1.0, 0.0, 1.0]).tolist()
    with pytest.raises(ValueError, match="not invertible"):
        read_transforms(_write(tmp_path, d))
    d = _base(tmp_path)
    d["frames"][0]["transform_matrix"] = np.diag([2.0, 2.0, 2.0, 1.0]).tolist()
    with pytest.raises(ValueError, match="rigid"):
        read_transforms(_write(tmp_path, d))
    d = _base(tmp_path)
    d["frames"][0]["time"] = 1.5
    with pytest.raises(ValueError, match=r"time must be in \[0, 1\]"):
        read_transforms(_write(tmp_path, d))
    d = _base(tmp_path)
    del d["camera_angle_x"]
    with pytest.raises(ValueError, match="intrinsics"):
        read_transforms(_write(tmp_path, d))
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_transforms(tmp_path / "bad.json")
    with pytest.raises(FileNotFoundError):
        read_transforms(tmp_path / "missing.json")


def test_images_of_different_sizes(tmp_path):
    from motion4d.io.image import write_image

    write_image(tmp_path / "a.png", np.zeros((6, 8, 3)))
    write_image(tmp_path / "b.png", np.zeros((7, 8, 3)))
    frames = [{"file_path": f"./{n}", "transform_matrix": np.eye(4).tolist()} for n in "ab"]
    p = _write(tmp_path, {"camera_angle_x": 0.8, "frames": frames})
    with pytest.raises(ValueError, match="expected 8x6 like the other frames"):
        load_split_images(read_transforms(p))  # size of the first image, checked per image
    p = _write(tmp_path, {"camera_angle_x": 0.8, "w": 8, "h": 6, "frames": frames})
    with pytest.raises(ValueError, match="expected 8x6"):
        load_split_images(read_transforms(p))


def test_nerfstudio_intrinsics_without_time(tmp_path):
    from motion4d.io.image import write_image

    write_image(tmp_path / "img.jpg", np.zeros((6, 8, 3)))
    _write(
        tmp_path,
        {
            "fl_x": 10.0,
            "fl_y": 11.0,
            "cx": 4.0,
            "cy": 3.0,
            "w": 8,
            "h": 6,
            "frames": [{"file_path": "img.jpg", "transform_matrix": np.eye(4).tolist()}],
        },
        "transforms.json",
    )
    split = read_transforms(find_transforms(tmp_path, "train"))
    assert split.frames[0].time == 0.0
    np.testing.assert_allclose(split.frames[0].camera.K, [[10, 0, 4], [0, 11, 3], [0, 0, 1]])
    # OpenGL identity = camera looking down -z: OpenCV rotation diag(1, -1, -1)
    np.testing.assert_allclose(split.frames[0].camera.R, np.diag([1.0, -1.0, -1.0]))


def test_scene_folders_lists_and_filters(tmp_path):
    for name in ("b", "a", "c"):
        (tmp_path / name).mkdir()
        if name != "c":  # c is not a scene: no transforms_train.json
            (tmp_path / name / "transforms_train.json").write_text("{}")
    assert [p.name for p in scene_folders(tmp_path)] == ["a", "b"]
    assert [p.name for p in scene_folders(tmp_path, "b,c")] == ["b"]
    with pytest.raises(FileNotFoundError, match="no scenes c under"):
        scene_folders(tmp_path, "c")
    with pytest.raises(FileNotFoundError, match="no scene folder"):
        scene_folders(tmp_path / "missing")
