"""Every file reader, attacked with random bytes, truncations and corrupted headers.

A reader given a damaged file must answer ``ValueError`` with a message (never another
exception, a crash, a hang, or an allocation of what a header claims): the CLI turns that
into a one-line error. A valid prefix or a harmless flip may also parse; then the result
must be well formed.
"""

from __future__ import annotations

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
    deadline=2000,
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


READERS: dict[str, tuple[str, Callable[[Path], object], Callable[[Path], None]]] = {
    "flo": (".flo", read_flo, _valid_flo),
    "kitti": (".png", read_kitti_flow, _valid_kitti),
    "ply": (".ply", read_gaussian_ply, _valid_ply),
    "hopkins": ("_truth.mat", read_hopkins, _valid_hopkins),
    "pfm": (".pfm", read_pfm, _valid_pfm),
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
    suffix, reader, _ = READERS[kind]
    path = tmp_path / f"random{suffix}"
    path.write_bytes(data)
    _check(reader, path)


@pytest.mark.parametrize("kind", sorted(READERS))
@FUZZ
@given(cut=st.floats(0.0, 1.0), flips=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255))))
def test_truncated_and_flipped(tmp_path, kind, cut, flips):
    suffix, reader, make = READERS[kind]
    good = tmp_path / f"good{suffix}"
    make(good)
    data = bytearray(good.read_bytes())
    for where, value in flips:
        data[int(where * (len(data) - 1))] = value
    bad = tmp_path / f"bad{suffix}"
    bad.write_bytes(bytes(data[: int(cut * len(data))]))
    _check(reader, bad)


@pytest.mark.parametrize("kind", sorted(READERS))
def test_empty_file(tmp_path, kind):
    suffix, reader, _ = READERS[kind]
    path = tmp_path / f"empty{suffix}"
    path.write_bytes(b"")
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
