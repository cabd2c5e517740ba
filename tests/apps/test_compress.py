import itertools

import numpy as np
import pytest

from motion4d.apps import (
    CODEC_VERSION,
    block_motion,
    compress_video,
    decompress_video,
    read_codec_header,
)
from motion4d.apps.transform_coding import psnr, rgb_to_planes
from motion4d.synth import Layer, make_layered_sequence, make_texture


def _u8(frames):
    return [(np.clip(f, 0, 1) * 255 + 0.5).astype(np.uint8) for f in frames]


@pytest.fixture(scope="module")
def layered():
    seq = make_layered_sequence(height=48, width=64, num_frames=5, rng=3)
    return _u8(seq.frames)


def _pan(num_frames=4, dx=3, dy=-2, size=(64, 80)):
    tex = make_texture(size[0] + 40, size[1] + 40, rng=5)
    return _u8(
        [
            tex[20 - dy * t : 20 - dy * t + size[0], 20 - dx * t : 20 - dx * t + size[1]]
            for t in range(num_frames)
        ]
    )


@pytest.mark.parametrize("mode", ["blocks", "difference", "none"])
def test_round_trip_decodes_what_the_encoder_reconstructed(layered, tmp_path, mode):
    out = tmp_path / f"{mode}.m4c"
    res = compress_video(layered, out, mode=mode, quant_step=4.0)
    decoded = list(decompress_video(out))
    assert len(decoded) == len(layered) == res.num_frames
    got = [psnr(a, b) for a, b in zip(layered, decoded, strict=True)]
    np.testing.assert_allclose(got, [s.psnr for s in res.frames], rtol=1e-9)
    assert min(got) > 28.0  # 4:2:0 chroma of a colour-noise texture bounds it
    assert res.bytes == out.stat().st_size
    assert read_codec_header(out)["mode"] == mode


def test_finer_quantizer_costs_more_and_decodes_better(layered, tmp_path):
    fine = compress_video(layered, tmp_path / "f.m4c", quant_step=2.0)
    coarse = compress_video(layered, tmp_path / "c.m4c", quant_step=16.0)
    assert fine.bytes > coarse.bytes and fine.bits > coarse.bits

    def luma_mse(path):
        dec = decompress_video(path)
        return np.mean(
            [
                np.mean((rgb_to_planes(a)[0] - rgb_to_planes(b)[0]) ** 2)
                for a, b in zip(layered, dec, strict=True)
            ]
        )

    # a uniform quantizer of step q leaves an error of variance about q^2 / 12
    assert luma_mse(tmp_path / "f.m4c") < 2.0**2 / 12 * 2
    assert luma_mse(tmp_path / "c.m4c") > 8 * luma_mse(tmp_path / "f.m4c")


def test_block_motion_recovers_a_pan():
    frames = _pan(dx=3, dy=-2)
    cur, ref = rgb_to_planes(frames[1])[0], rgb_to_planes(frames[0])[0]
    mv = block_motion(cur, ref, search_radius=5)
    # frame 1 shows frame 0 moved by (+3, -2): cur(x) = ref(x - (3, -2))
    np.testing.assert_array_equal(
        mv[1:-1, 1:-1].reshape(-1, 2), [[-3.0, 2.0]] * mv[1:-1, 1:-1, 0].size
    )


def test_motion_compensation_halves_the_residual_of_frame_differencing(tmp_path):
    frames = _pan(num_frames=4)
    blocks = compress_video(frames, tmp_path / "b.m4c", mode="blocks", quant_step=4.0)
    diff = compress_video(frames, tmp_path / "d.m4c", mode="difference", quant_step=4.0)
    assert blocks.residual_energy <= 0.5 * diff.residual_energy
    assert blocks.bits < diff.bits


def test_sprites_round_trip(tmp_path):
    layers = [
        Layer("full", (32, 24), (10, 10), (1.0, 0.0), texture_seed=1),
        Layer("rectangle", (22, 24), (10, 8), (-2.0, 0.5), texture_seed=2),
    ]
    seq = make_layered_sequence(height=48, width=64, num_frames=4, layers=layers, rng=0)
    frames = _u8(seq.frames)
    out = tmp_path / "s.m4c"
    res = compress_video(
        frames, out, mode="sprites", quant_step=4.0, num_layers=2, flow_method="lucas-kanade"
    )
    decoded = list(decompress_video(out))
    assert [s.kind for s in res.frames] == ["R"] * 4
    assert [s.index for s in res.frames] == [0, 1, 2, 3]
    # a full group inside the stream and a shorter one at its end
    two = compress_video(
        frames, tmp_path / "g.m4c", mode="sprites", gop=3, num_layers=2, flow_method="lucas-kanade"
    )
    assert [s.index for s in two.frames] == [0, 1, 2, 3]
    assert [s.kind for s in two.frames] == ["R", "R", "R", "I"]
    got = [psnr(a, b) for a, b in zip(frames, decoded, strict=True)]
    np.testing.assert_allclose(got, [s.psnr for s in res.frames], rtol=1e-9)
    assert min(got) > 30.0


def test_bad_input(layered, tmp_path):
    out = tmp_path / "one.m4c"
    with pytest.raises(ValueError, match="at least 2"):
        compress_video(layered[:1], out)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="unknown mode"):
        compress_video(layered, out, mode="sprite")
    with pytest.raises(ValueError, match="uint8 RGB"):
        compress_video([f[..., 0] for f in layered], out)
    good = tmp_path / "ok.m4c"
    compress_video(layered[:3], good)
    blob = bytearray(good.read_bytes())
    blob[8:10] = (CODEC_VERSION + 1).to_bytes(2, "little")
    (tmp_path / "v.m4c").write_bytes(bytes(blob))
    with pytest.raises(ValueError, match="codec version"):
        list(decompress_video(tmp_path / "v.m4c"))
    (tmp_path / "t.m4c").write_bytes(good.read_bytes()[:-40])
    with pytest.raises(ValueError, match=r"truncated|corrupt"):
        list(decompress_video(tmp_path / "t.m4c"))


def test_real_clip_motion_compensation(shared_data, tmp_path):
    from motion4d.io import VideoReader

    path = shared_data / "videos" / "realshort.mp4"
    if not path.is_file():
        pytest.skip("realshort.mp4 not available")
    frames = list(itertools.islice(VideoReader(path), 5))
    blocks = compress_video(frames, tmp_path / "b.m4c", mode="blocks", quant_step=8.0)
    diff = compress_video(frames, tmp_path / "d.m4c", mode="difference", quant_step=8.0)
    assert blocks.residual_energy <= 0.5 * diff.residual_energy


def test_range_coder_round_trip_and_rate():
    from motion4d.apps.range_coder import range_decode, range_encode
    from motion4d.apps.transform_coding import symbol_bits

    rng = np.random.default_rng(0)
    n = 50000
    ctx = rng.integers(0, 8, n)
    values = np.minimum(rng.geometric(0.2 + 0.08 * ctx) - 1, 200)
    values[rng.random(n) < 0.001] = 60000  # escapes
    data = range_encode(values, ctx, 8)
    np.testing.assert_array_equal(range_decode(data, ctx, 8), values)
    # adaptive coding stays within a few percent of the static entropy of each context
    bound = sum(symbol_bits(values[ctx == c]) for c in range(8)) / 8
    assert len(data) < 1.05 * bound
    with pytest.raises(ValueError, match="truncated"):
        range_decode(data[: len(data) // 2], ctx, 8)


def test_pad_outside_keeps_the_region_and_zeroes_empty_blocks():
    from motion4d.apps.transform_coding import forward_dct, pad_outside, quantize

    tex = make_texture(32, 48, rng=4, color=False) * 255.0
    yy, xx = np.mgrid[0:32, 0:48]
    inside = (xx - 20) ** 2 + ((yy - 14) * 1.5) ** 2 < 150
    padded = pad_outside(tex, inside)
    np.testing.assert_array_equal(padded[inside], tex[inside].astype(np.float32))
    empty = ~inside.reshape(4, 8, 6, 8).any(axis=(1, 3))
    levels = quantize(forward_dct(padded - 128.0), 8.0)
    assert empty.any() and not levels[empty].any()
    # the padded boundary blocks cost fewer levels than a hard edge to the flat fill
    hard = quantize(forward_dct(np.where(inside, tex, 128.0) - 128.0), 8.0)
    assert np.count_nonzero(levels) < 0.8 * np.count_nonzero(hard)


def _two_layer_clip(num_frames):
    layers = [
        Layer("full", (32, 24), (10, 10), (0.6, 0.3), texture_seed=1),
        Layer("rectangle", (22, 24), (10, 8), (-1.5, 0.5), texture_seed=2),
    ]
    seq = make_layered_sequence(height=48, width=64, num_frames=num_frames, layers=layers, rng=0)
    return _u8(seq.frames)


def test_sprites_predict_better_than_differencing_and_break_down(tmp_path):
    from motion4d.apps import stream_breakdown

    frames = _two_layer_clip(10)
    opts = {"quant_step": 8.0, "num_layers": 2, "flow_method": "lucas-kanade"}
    sprites = compress_video(frames, tmp_path / "s.m4c", mode="sprites", **opts)
    diff = compress_video(frames, tmp_path / "d.m4c", mode="difference", quant_step=8.0)
    # frame 0 has no previous frame: compare the frames both predict
    energy = [s.residual_energy for s in sprites.frames[1:]]
    assert np.mean(energy) < 0.7 * diff.residual_energy
    parts = stream_breakdown(sprites.path)
    assert sum(parts.values()) == sprites.bytes
    assert parts["sprite_textures"] > 0 and parts["R"] > 0
    decoded = list(decompress_video(sprites.path))
    got = [psnr(a, b) for a, b in zip(frames, decoded, strict=True)]
    np.testing.assert_allclose(got, [s.psnr for s in sprites.frames], rtol=1e-9)
    # a corrupt macroblock-mode part is refused in one line
    blob = bytearray(sprites.path.read_bytes())
    at = parts["header"] + 2
    for _ in range(4):  # the sprite group's parts
        at += 4 + int.from_bytes(blob[at : at + 4], "little")
    assert blob[at : at + 2] == b"R\x03"
    n = int.from_bytes(blob[at + 2 : at + 6], "little")
    blob[at + 6 : at + 6 + n] = bytes(range(7, 7 + n))
    (tmp_path / "c.m4c").write_bytes(bytes(blob))
    with pytest.raises(ValueError, match="corrupt: bad sprite-predicted frame"):
        list(decompress_video(tmp_path / "c.m4c"))


def test_pack_symbols_round_trip_with_carried_models():
    from motion4d.apps.range_coder import new_tables
    from motion4d.apps.transform_coding import pack_symbols, unpack_symbols

    rng = np.random.default_rng(1)
    chunks = [rng.integers(-3, 4, 40) for _ in range(3)]
    ctx = [np.arange(40) % 3 for _ in chunks]
    enc, dec = new_tables(3), new_tables(3)
    data = [pack_symbols(v, c, enc) for v, c in zip(chunks, ctx, strict=True)]
    for blob, v, c in zip(data, chunks, ctx, strict=True):
        np.testing.assert_array_equal(unpack_symbols(blob, c, dec), v)
    # the models learn: the last chunk costs less than the first would with fresh models
    assert len(data[-1]) < len(pack_symbols(chunks[-1], ctx[-1], new_tables(3)))
