"""Every file reader, attacked with random bytes, truncations and corrupted headers.

A reader given a damaged file must answer ``ValueError`` with a message (never another
exception, a crash, a hang, or an allocation of what a header claims): the CLI turns that
into a one-line error. A valid prefix or a harmless flip may also parse; then the result
must be well formed.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import scipy.io as sio
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motion4d.io.disparity import read_pfm, write_pfm
from motion4d.io.flo import read_flo, read_kitti_flow, write_flo, write_kitti_flow
from motion4d.io.hopkins import read_hopkins
from motion4d.io.ply import GaussianPly, read_gaussian_ply, write_gaussian_ply

FUZZ = settings(
    max_examples=40,
    derandomize=True,  # the same examples on every run: CI stays reproducible
    deadline=10_000,  # generous for a loaded 2-core CI box; a hang still fails
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _valid_flo(path: Path) -> None:
    write_flo(path, np.random.default_rng(0).normal(size=(5, 7, 2)).astype(np.float32))


def _valid_kitti(path: Path) -> None:
    write_kitti_flow(path, np.random.default_rng(0).normal(size=(5, 7, 2)).astype(np.float32))


def _valid_ply(path: Path) -> None:
    n = 4
    rng = np.random.default_rng(0)
    write_gaussian_ply(
        path,
        GaussianPly(
            means=rng.normal(size=(n, 3)).astype(np.float32),
            sh_dc=rng.normal(size=(n, 3)).astype(np.float32),
            sh_rest=np.zeros((n, 3, 3), np.float32),
            opacity_logits=np.zeros(n, np.float32),
            log_scales=np.full((n, 3), -2.0, np.float32),
            quats=np.tile(np.float32([1, 0, 0, 0]), (n, 1)),
        ),
    )


def _valid_hopkins(path: Path) -> None:
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(size=(2, 6, 4)), np.ones((1, 6, 4))])
    sio.savemat(path, {"x": x, "y": x, "s": np.array([[1], [1], [1], [2], [2], [2]], np.uint8)})


def _valid_pfm(path: Path) -> None:
    write_pfm(path, np.random.default_rng(0).random((5, 7)).astype(np.float32) * 20)


def _valid_tracks(path: Path) -> None:
    from motion4d.io.tracks import save_tracks
    from motion4d.types import Tracks

    pts = np.random.default_rng(0).normal(size=(3, 5, 2)).astype(np.float32)
    save_tracks(path, Tracks(pts, np.ones((3, 5), bool)))


def _valid_transforms(path: Path) -> None:
    frames = [
        {"file_path": f"./train/r_{i}", "time": i / 2, "transform_matrix": np.eye(4).tolist()}
        for i in range(3)
    ]
    path.write_text(json.dumps({"camera_angle_x": 0.69, "w": 8, "h": 8, "frames": frames}))


def _valid_panoptic(path: Path) -> None:
    k = [[[[10.0, 0, 4], [0, 10.0, 4], [0, 0, 1]]] * 2] * 2
    w2c = [[np.eye(4).tolist()] * 2] * 2
    fn = [[f"{c}/{t:06d}.jpg" for c in range(2)] for t in range(2)]
    path.write_text(json.dumps({"w": 8, "h": 8, "k": k, "w2c": w2c, "fn": fn,
                                "cam_id": [[0, 1], [0, 1]]}))  # fmt: skip


def _valid_colmap_images(path: Path) -> None:
    (path.parent / "cameras.txt").write_text("# cameras\n1 PINHOLE 8 8 10 10 4 4\n")
    path.write_text("# images\n1 1 0 0 0 0 0 0 1 a.png\n\n2 1 0 0 0 0.1 0 0 1 b.png\n\n")


def _read_transforms(path: Path):
    from motion4d.io.scene import read_transforms

    return read_transforms(path, check_images=False)


def _read_panoptic(path: Path):
    from motion4d.io.panoptic import read_panoptic

    return read_panoptic(path, check_images=False)


def _read_colmap(path: Path):
    from motion4d.io.poses import read_colmap_cameras

    return read_colmap_cameras(path.parent)


def _valid_model(path: Path) -> None:
    from motion4d.fourd.model_io import write_model_file

    rng = np.random.default_rng(0)
    write_model_file(path, "static", {"means": rng.normal(size=(4, 3))}, {"sh_degree": 0})


def _read_model(path: Path):
    from motion4d.fourd.model_io import read_model_file

    return read_model_file(path)


def _read_tracks(path: Path):
    from motion4d.io.tracks import load_tracks

    return load_tracks(path)


READERS: dict[str, tuple[str, Callable[[Path], object], Callable[[Path], None]]] = {
    "flo": (".flo", read_flo, _valid_flo),
    "kitti": (".png", read_kitti_flow, _valid_kitti),
    "ply": (".ply", read_gaussian_ply, _valid_ply),
    "hopkins": ("_truth.mat", read_hopkins, _valid_hopkins),
    "pfm": (".pfm", read_pfm, _valid_pfm),
    "tracks": (".npz", _read_tracks, _valid_tracks),
    "model": ("model.npz", _read_model, _valid_model),
    "transforms": ("transforms_train.json", _read_transforms, _valid_transforms),
    "panoptic": ("train_meta.json", _read_panoptic, _valid_panoptic),
    "colmap": ("images.txt", _read_colmap, _valid_colmap_images),
}


def _check(reader: Callable[[Path], object], path: Path) -> None:
    try:
        result = reader(path)
    except ValueError as err:
        assert str(err), "a ValueError must say what is wrong"
        assert "\n" not in str(err).strip()
        return
    assert result is not None


@pytest.mark.parametrize("kind", sorted(READERS))
@FUZZ
@given(data=st.binary(max_size=512))
def test_random_bytes(tmp_path, kind, data):
    suffix, reader, make = READERS[kind]
    path = tmp_path / (suffix if suffix[0] != "." else f"random{suffix}")
    make(path)  # companion files (COLMAP's cameras.txt) stay valid
    path.write_bytes(data)
    _check(reader, path)


@pytest.mark.parametrize("kind", sorted(READERS))
@FUZZ
@given(cut=st.floats(0.0, 1.0), flips=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255))))
def test_truncated_and_flipped(tmp_path, kind, cut, flips):
    suffix, reader, make = READERS[kind]
    (tmp_path / "good").mkdir(exist_ok=True)
    good = tmp_path / "good" / (suffix if suffix[0] != "." else f"good{suffix}")
    make(good)
    data = bytearray(good.read_bytes())
    for where, value in flips:
        data[int(where * (len(data) - 1))] = value
    (tmp_path / "bad").mkdir(exist_ok=True)
    if (tmp_path / "good" / "cameras.txt").exists():
        (tmp_path / "bad" / "cameras.txt").write_bytes(
            (tmp_path / "good" / "cameras.txt").read_bytes()
        )
    bad = tmp_path / "bad" / (suffix if suffix[0] != "." else f"bad{suffix}")
    bad.write_bytes(bytes(data[: int(cut * len(data))]))
    _check(reader, bad)


@pytest.mark.parametrize("kind", sorted(READERS))
def test_empty_file(tmp_path, kind):
    suffix, reader, make = READERS[kind]
    path = tmp_path / (suffix if suffix[0] != "." else f"empty{suffix}")
    make(path)
    path.write_bytes(b"")
    if kind == "colmap":  # an empty images.txt is a model with no registered image
        assert reader(path) == {}
        return
    with pytest.raises(ValueError):
        reader(path)


def test_flo_header_claiming_gigabytes_is_refused_before_allocating(tmp_path):
    path = tmp_path / "huge.flo"
    path.write_bytes(struct.pack("<fii", 202021.25, 60000, 60000) + b"\0" * 64)
    with pytest.raises(ValueError, match="truncated"):
        read_flo(path)


def test_pfm_header_claiming_gigabytes_is_refused(tmp_path):
    path = tmp_path / "huge.pfm"
    path.write_bytes(b"Pf\n60000 60000\n-1.0\n" + b"\0" * 64)
    with pytest.raises(ValueError):
        read_pfm(path)


def test_ply_header_claiming_a_billion_vertices_is_refused(tmp_path):
    good = tmp_path / "good.ply"
    _valid_ply(good)
    data = good.read_bytes().replace(b"element vertex 4", b"element vertex 1000000000")
    bad = tmp_path / "huge.ply"
    bad.write_bytes(data)
    with pytest.raises(ValueError):
        read_gaussian_ply(bad)
