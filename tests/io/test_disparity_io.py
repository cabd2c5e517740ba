import numpy as np
import pytest

from motion4d.io import read_disparity, read_pfm, write_pfm


@pytest.mark.parametrize("shape", [(5, 7), (4, 6, 3)])
def test_pfm_round_trip(tmp_path, shape):
    a = np.random.default_rng(0).normal(size=shape).astype(np.float32)
    a.flat[0] = np.inf
    write_pfm(tmp_path / "a.pfm", a)
    b = read_pfm(tmp_path / "a.pfm")
    np.testing.assert_array_equal(a, b)


def test_pfm_big_endian_bottom_up(tmp_path):
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    body = np.ascontiguousarray(a[::-1], dtype=">f4").tobytes()
    (tmp_path / "b.pfm").write_bytes(b"Pf\n3 2\n1.0\n" + body)
    np.testing.assert_array_equal(read_pfm(tmp_path / "b.pfm"), a)


def test_bad_pfm(tmp_path):
    (tmp_path / "t.pfm").write_bytes(b"Pf\n3 2\n-1.0\n" + b"\0" * 8)
    with pytest.raises(ValueError, match="truncated"):
        read_pfm(tmp_path / "t.pfm")
    (tmp_path / "x.pfm").write_bytes(b"P6\n3 2\n255\n")
    with pytest.raises(ValueError, match="not a PFM"):
        read_pfm(tmp_path / "x.pfm")
    with pytest.raises(FileNotFoundError):
        read_pfm(tmp_path / "missing.pfm")


def test_read_scaled_disparity(tmp_path):
    import cv2

    raw = np.array([[0, 16, 32]], np.uint8)
    cv2.imwrite(str(tmp_path / "d.pgm"), raw)
    d = read_disparity(tmp_path / "d.pgm", scale=16)
    assert np.isnan(d[0, 0]) and d[0, 1] == 1.0 and d[0, 2] == 2.0
