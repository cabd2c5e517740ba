import numpy as np
import pytest
from scipy import io as sio

from motion4d.io.matv5 import UnsupportedMat, read_numeric_mat


def _variables(rng):
    return {
        "x": rng.normal(size=(3, 17, 5)),  # a Hopkins-like 3 x P x F array
        "s": np.repeat([1.0, 2.0, 3.0], 4)[:, None],  # small integers: stored as uint8
        "K": np.eye(3) * 500.0,
        "width": np.array([[640.0]]),
        "i32": rng.integers(-(2**20), 2**20, (4, 3)).astype(np.int32),
        "f32": rng.normal(size=(2, 6)).astype(np.float32),
        "z": rng.normal(size=(3, 2)) + 1j * rng.normal(size=(3, 2)),
        "flag": np.array([[True, False, True]]),
        "empty": np.zeros((0, 3)),
    }


@pytest.mark.parametrize("compressed", [False, True])
def test_numeric_variables_match_scipy(tmp_path, compressed):
    rng = np.random.default_rng(0)
    path = tmp_path / "v.mat"
    sio.savemat(
        path, {**_variables(rng), "name": "a string", "cell": [[1, "a"]]}, do_compression=compressed
    )
    ref = sio.loadmat(path)
    ours = read_numeric_mat(str(path))
    numeric = {k for k, v in ref.items() if not k.startswith("__") and v.dtype.kind in "biufc"}
    assert set(ours) == numeric  # the char and cell variables are skipped
    assert {"x", "s", "K", "z", "flag", "empty"} <= numeric
    for key in numeric:
        assert ours[key].shape == ref[key].shape, key
        np.testing.assert_array_equal(ours[key], ref[key].astype(ours[key].dtype), err_msg=key)
        if key != "flag":
            assert ours[key].dtype == ref[key].dtype, key


def test_not_level5_or_corrupt(tmp_path):
    v73 = tmp_path / "v73.mat"
    header = bytearray(b"MATLAB 7.3 MAT-file".ljust(128, b" "))
    header[124:128] = b"\x00\x02IM"
    v73.write_bytes(bytes(header) + b"\x89HDF")
    with pytest.raises(UnsupportedMat, match="version"):
        read_numeric_mat(str(v73))
    short = tmp_path / "short.mat"
    short.write_bytes(b"MATLAB")
    with pytest.raises(UnsupportedMat):
        read_numeric_mat(str(short))
    good = tmp_path / "good.mat"
    sio.savemat(good, {"x": np.arange(100.0)}, do_compression=True)
    cut = tmp_path / "cut.mat"
    cut.write_bytes(good.read_bytes()[:-20])
    with pytest.raises(ValueError, match=r"corrupt|truncated"):
        read_numeric_mat(str(cut))
