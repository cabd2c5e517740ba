import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motion4d.io.ply import GaussianPly, read_gaussian_ply, write_gaussian_ply

# the 3DGS properties after the colour coefficients, in file order
TAIL = ["opacity", *(f"scale_{i}" for i in range(3)), *(f"rot_{i}" for i in range(4))]


def _random(n, k, seed=0):
    rng = np.random.default_rng(seed)
    return GaussianPly(
        means=rng.normal(size=(n, 3)),
        sh_dc=rng.normal(size=(n, 3)),
        sh_rest=rng.normal(size=(n, k, 3)),
        opacity_logits=rng.normal(size=n),
        log_scales=rng.normal(size=(n, 3)),
        quats=rng.normal(size=(n, 4)),
    )


@pytest.mark.parametrize("k", [0, 3, 15])
def test_round_trip(tmp_path, k):
    g = _random(7, k)
    write_gaussian_ply(tmp_path / "g.ply", g)
    back = read_gaussian_ply(tmp_path / "g.ply")
    for name in ("means", "sh_dc", "sh_rest", "opacity_logits", "log_scales", "quats"):
        np.testing.assert_array_equal(getattr(back, name), getattr(g, name))


def test_standard_layout(tmp_path):
    g = _random(2, 3)
    write_gaussian_ply(tmp_path / "g.ply", g)
    data = (tmp_path / "g.ply").read_bytes()
    header = data[: data.index(b"end_header")].decode()
    props = [ln.split()[-1] for ln in header.splitlines() if ln.startswith("property")]
    assert props[:9] == ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    assert props[9:18] == [f"f_rest_{i}" for i in range(9)]
    assert props[18:] == TAIL
    assert "binary_little_endian" in header
    body = np.frombuffer(data[data.index(b"end_header\n") + 11 :], "<f4").reshape(2, -1)
    # f_rest is channel-major: f_rest_0..2 are the red coefficients 1..3
    np.testing.assert_array_equal(body[0, 9:12], g.sh_rest[0, :, 0])
    np.testing.assert_array_equal(body[0, 18], g.opacity_logits[0])


def test_ascii_ply(tmp_path):
    names = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", *TAIL]
    text = (
        "ply\nformat ascii 1.0\nelement vertex 1\n"
        + "".join(f"property float {n}\n" for n in names)
        + "end_header\n"
        + " ".join(str(i) for i in range(len(names)))
        + "\n"
    )
    (tmp_path / "a.ply").write_text(text)
    g = read_gaussian_ply(tmp_path / "a.ply")
    np.testing.assert_array_equal(g.quats[0], [10, 11, 12, 13])
    assert g.sh_rest.shape == (1, 0, 3)


def test_missing_property_and_truncated(tmp_path):
    g = _random(4, 0)
    write_gaussian_ply(tmp_path / "g.ply", g)
    data = (tmp_path / "g.ply").read_bytes()
    (tmp_path / "t.ply").write_bytes(data[:-5])
    with pytest.raises(ValueError, match="truncated"):
        read_gaussian_ply(tmp_path / "t.ply")
    (tmp_path / "m.ply").write_bytes(data.replace(b"property float opacity\n", b""))
    with pytest.raises(ValueError, match="missing the properties opacity"):
        read_gaussian_ply(tmp_path / "m.ply")
    (tmp_path / "x.ply").write_bytes(b"not a ply")
    with pytest.raises(ValueError, match="not a PLY"):
        read_gaussian_ply(tmp_path / "x.ply")


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_rejected(tmp_path_factory, blob):
    # "ply" then random bytes is never a valid Gaussian PLY (no header with end_header
    # and the 3DGS properties): it must be refused with ValueError, nothing else
    p = tmp_path_factory.mktemp("ply") / "r.ply"
    p.write_bytes(b"ply\n" + blob)
    with pytest.raises(ValueError):
        read_gaussian_ply(p)


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_truncated_file_rejected(tmp_path_factory, data):
    # a valid file cut anywhere (header or body) is corrupt: ValueError, never a partial read
    p = tmp_path_factory.mktemp("ply") / "t.ply"
    write_gaussian_ply(p, _random(5, 3))
    full = p.read_bytes()
    cut = data.draw(st.integers(min_value=0, max_value=len(full) - 1))
    p.write_bytes(full[:cut])
    with pytest.raises(ValueError):
        read_gaussian_ply(p)
