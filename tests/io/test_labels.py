import numpy as np
import pytest

from motion4d.io import (
    UNLABELLED_CODE,
    decode_label_map,
    encode_label_map,
    read_label_map,
    write_image,
    write_label_map,
)


def test_round_trip_with_unlabelled(tmp_path):
    labels = np.arange(-1, 253, dtype=np.int32).reshape(2, 127)
    write_label_map(tmp_path / "l.png", labels)
    back = read_label_map(tmp_path / "l.png")
    assert back.dtype == np.int32
    np.testing.assert_array_equal(back, labels)
    codes = encode_label_map(labels)
    assert codes.dtype == np.uint8 and codes[0, 0] == UNLABELLED_CODE
    np.testing.assert_array_equal(decode_label_map(codes), labels)


def test_too_many_layers_and_bad_files(tmp_path):
    with pytest.raises(ValueError, match="8-bit label maps"):
        encode_label_map(np.array([0, 255]))
    with pytest.raises(ValueError, match="8-bit label maps"):
        encode_label_map(np.array([-2, 0]))
    with pytest.raises(ValueError, match=r"shape \(H, W\)"):
        write_label_map(tmp_path / "x.png", np.zeros((2, 2, 2), np.int32))
    write_image(tmp_path / "rgb.png", np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="8-bit gray label map"):
        read_label_map(tmp_path / "rgb.png")
    (tmp_path / "bad.png").write_bytes(b"\x89PNG garbage")
    with pytest.raises(ValueError, match="not a readable image"):
        read_label_map(tmp_path / "bad.png")
    with pytest.raises(FileNotFoundError):
        read_label_map(tmp_path / "missing.png")
