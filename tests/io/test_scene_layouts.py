"""D-NeRF RGBA on white, files without w/h, Panoptic meta, --max-size, path escapes."""

import json

import cv2
import numpy as np
import pytest

from motion4d.io.panoptic import read_panoptic
from motion4d.io.scene import read_transforms

pytest.importorskip("torch")

from motion4d.fourd.data import load_cameras, load_scene


def _rgba(path, h=24, w=32):
    img = np.zeros((h, w, 4), np.uint8)
    img[..., 2] = 255  # red in BGRA
    img[:, : w // 2, 3] = 255  # left half opaque, right half transparent
    cv2.imwrite(str(path), img)


def _dnerf(root, split="train", n=2, with_size=False, images=True):
    (root / split).mkdir(parents=True, exist_ok=True)
    frames = []
    for i in range(n):
        if images:
            _rgba(root / split / f"r_{i}.png")
        c2w = np.eye(4)
        c2w[2, 3] = 4.0 + i
        frames.append(
            {"file_path": f"./{split}/r_{i}", "transform_matrix": c2w.tolist(), "time": i / 2}
        )
    data = {"camera_angle_x": 0.7, "frames": frames}
    if with_size:
        data.update(w=32, h=24)
    (root / f"transforms_{split}.json").write_text(json.dumps(data))


def test_rgba_composited_on_white_by_default(tmp_path):
    _dnerf(tmp_path)
    sc = load_scene(tmp_path)
    assert sc.background == (1.0, 1.0, 1.0)
    np.testing.assert_allclose(sc.images[:, :, :16], np.broadcast_to([1, 0, 0], (2, 24, 16, 3)))
    np.testing.assert_allclose(sc.images[:, :, 16:], 1.0)  # transparent -> white
    black = load_scene(tmp_path, background=(0, 0, 0))
    np.testing.assert_allclose(black.images[:, :, 16:], 0.0)


def test_size_from_first_image_or_train_split(tmp_path):
    _dnerf(tmp_path)  # no w / h in the file: real D-NeRF files carry camera_angle_x only
    sp = read_transforms(tmp_path / "transforms_train.json")
    assert (sp.width, sp.height) == (32, 24)
    _dnerf(tmp_path, "test", images=False)  # rendering targets: no images at all
    sp, cams = load_cameras(tmp_path / "transforms_test.json")
    assert (cams[0].width, cams[0].height) == (32, 24)
    fx = 0.5 * 32 / np.tan(0.35)
    assert cams[0].K[0, 0] == pytest.approx(fx)
    alone = tmp_path / "alone"
    _dnerf(alone, "test", images=False)
    with pytest.raises(ValueError, match="size unknown"):
        load_cameras(alone / "transforms_test.json")
    _, cams = load_cameras(alone / "transforms_test.json", size=(32, 24))
    assert (cams[0].width, cams[0].height) == (32, 24)


def test_max_size_scales_images_and_intrinsics(tmp_path):
    _dnerf(tmp_path, with_size=True)
    full = load_scene(tmp_path)
    half = load_scene(tmp_path, max_size=16)
    assert half.images.shape == (2, 12, 16, 3)
    np.testing.assert_allclose(half.cameras[0].K[:2], full.cameras[0].K[:2] * 0.5)
    np.testing.assert_allclose(half.images, full.images.reshape(2, 12, 2, 16, 2, 3).mean((2, 4)))
    _, cams = load_cameras(tmp_path / "transforms_train.json", max_size=16)
    assert (cams[0].width, cams[0].height) == (16, 12)


def test_paths_may_not_leave_the_scene_folder(tmp_path):
    _dnerf(tmp_path, with_size=True)
    data = json.loads((tmp_path / "transforms_train.json").read_text())
    for bad in ("../outside", "/etc/passwd", "train/../../x"):
        data["frames"][0]["file_path"] = bad
        (tmp_path / "transforms_train.json").write_text(json.dumps(data))
        with pytest.raises(ValueError, match="scene folder"):
            read_transforms(tmp_path / "transforms_train.json", check_images=False)


def _panoptic(root, times=3, cams=2, w=32, h=24):
    (root / "ims").mkdir(parents=True)
    meta = {"w": w, "h": h, "k": [], "w2c": [], "fn": [], "cam_id": []}
    for t in range(times):
        ks, w2cs, fns, ids = [], [], [], []
        for c in range(cams):
            (root / "ims" / str(c)).mkdir(exist_ok=True)
            fn = f"{c}/{t:06d}.jpg"
            img = np.full((h, w, 3), 40 * c + 10 * t, np.uint8)
            cv2.imwrite(str(root / "ims" / fn), img)
            w2c = np.eye(4)
            w2c[0, 3] = c
            w2c[2, 3] = 5.0
            ks.append([[20.0, 0, 16], [0, 20.0, 12], [0, 0, 1]])
            w2cs.append(w2c.tolist())
            fns.append(fn)
            ids.append(c)
        for k, v in zip(("k", "w2c", "fn", "cam_id"), (ks, w2cs, fns, ids), strict=True):
            meta[k].append(v)
    (root / "train_meta.json").write_text(json.dumps(meta))
    return meta


def test_panoptic_layout(tmp_path):
    _panoptic(tmp_path)
    sc = load_scene(tmp_path)
    assert sc.images.shape == (6, 24, 32, 3)
    np.testing.assert_allclose(sc.times, [0, 0, 0.5, 0.5, 1, 1])
    assert sc.views.tolist() == [0, 1, 0, 1, 0, 1]
    np.testing.assert_allclose(sc.cameras[1].t, [1, 0, 5])
    assert sc.background == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(sc.images[3], 50 / 255, atol=2 / 255)  # camera 1, time 1
    half = load_scene(tmp_path, max_size=16)
    assert half.images.shape == (6, 12, 16, 3) and half.cameras[0].K[0, 0] == pytest.approx(10)


def test_transforms_and_panoptic_files_fail_alike(tmp_path):
    for read, name, what in (
        (read_transforms, "transforms_train.json", "transforms file"),
        (read_panoptic, "train_meta.json", "meta file"),
    ):
        with pytest.raises(FileNotFoundError, match=f"no such {what}"):
            read(tmp_path / name)
        (tmp_path / name).write_text("[1, 2]")
        with pytest.raises(ValueError, match="must hold a JSON object; got list"):
            read(tmp_path / name)
        (tmp_path / name).write_text("{")
        with pytest.raises(ValueError, match="not valid JSON"):
            read(tmp_path / name)


def test_panoptic_lists_must_agree(tmp_path):
    meta = _panoptic(tmp_path)
    meta["fn"] = meta["fn"][:2]
    (tmp_path / "train_meta.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="disagree"):
        read_panoptic(tmp_path / "train_meta.json")
    meta = _panoptic(tmp_path / "b")
    meta["cam_id"][1] = meta["cam_id"][1][:1]
    (tmp_path / "b" / "train_meta.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="disagree"):
        read_panoptic(tmp_path / "b" / "train_meta.json")
