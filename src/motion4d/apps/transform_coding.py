"""Transform coding of image planes: YCbCr 4:2:0, 8 x 8 DCT, uniform quantizer, entropy.

The intra and residual coder of `motion4d.apps.compress`, in the JPEG / MPEG
tradition (Wallace [1]_): frames go to Y'CbCr (ITU-R BT.601, full range) with
the chroma planes averaged over 2 x 2 pixels; every plane is cut into 8 x 8
blocks, transformed by the orthonormal 2D DCT-II, and quantized with one step
`quant_step` for every coefficient and a dead-zone rounding offset (H.264's
intra offset of 1/3 [2]_). `entropy_bits` estimates the bits an adaptive
entropy coder would spend: the zeroth-order empirical entropy of the quantized
levels, one distribution per coefficient position and plane kind (luma, chroma).
`pack_levels` is the byte form the codec actually writes: levels ordered
frequency-major (all DC terms, then every (0, 1) term, ...), mapped to unsigned
integers (zig-zag sign folding) and range-coded with one adaptive model per
context of `entropy_bits` (`motion4d.apps.range_coder`), so the file approaches
the estimate. Side information (motion vectors, sprite masks and transforms)
goes through LZMA (`pack_integers`).

References
----------
.. [1] G. K. Wallace, "The JPEG still picture compression standard",
   Communications of the ACM 34(4), 1991.
.. [2] T. Wiegand, G. J. Sullivan, G. Bjontegaard, A. Luthra, "Overview of the
   H.264/AVC video coding standard", IEEE TCSVT 13(7), 2003.
.. [3] A. Kaup, "Object-based texture coding of moving video in MPEG-4", IEEE TCSVT
   9(1), 1999.
"""

from __future__ import annotations

import lzma

import numpy as np

__all__ = [
    "LEVEL_CONTEXTS",
    "MACROBLOCK",
    "dequantize",
    "entropy_bits",
    "forward_dct",
    "inverse_dct",
    "pack_integers",
    "pack_levels",
    "pack_symbols",
    "pad_outside",
    "padded_size",
    "planes_to_rgb",
    "psnr",
    "quantize",
    "rgb_to_planes",
    "symbol_bits",
    "unpack_integers",
    "unpack_levels",
    "unpack_symbols",
]

MACROBLOCK = 16
_DEAD_ZONE = 1.0 / 3.0
_LZMA_FILTERS = [{"id": lzma.FILTER_LZMA2, "preset": 9, "dict_size": 1 << 20}]

# ITU-R BT.601 full-range RGB -> Y'CbCr
_RGB_TO_YCC = np.array(
    [[0.299, 0.587, 0.114], [-0.168736, -0.331264, 0.5], [0.5, -0.418688, -0.081312]]
)
_YCC_TO_RGB = np.linalg.inv(_RGB_TO_YCC)


def padded_size(height: int, width: int) -> tuple[int, int]:
    """Frame size rounded up to whole macroblocks (16 x 16)."""
    return -(-height // MACROBLOCK) * MACROBLOCK, -(-width // MACROBLOCK) * MACROBLOCK


def rgb_to_planes(frame: np.ndarray) -> list[np.ndarray]:
    """RGB frame to Y, Cb, Cr planes (4:2:0), edge-padded to whole macroblocks.

    Parameters
    ----------
    frame : ndarray of shape (H, W, 3), uint8

    Returns
    -------
    list of three float32 arrays
        Y of shape (Hp, Wp), Cb and Cr of shape (Hp / 2, Wp / 2), values in [0, 255]
        (chroma centred on 128).
    """
    h, w = frame.shape[:2]
    hp, wp = padded_size(h, w)
    rgb = np.pad(frame, ((0, hp - h), (0, wp - w), (0, 0)), mode="edge").astype(np.float32)
    ycc = rgb @ _RGB_TO_YCC.T.astype(np.float32)
    ycc[..., 1:] += 128.0
    chroma = ycc[..., 1:].reshape(hp // 2, 2, wp // 2, 2, 2).mean(axis=(1, 3))
    return [ycc[..., 0], chroma[..., 0].copy(), chroma[..., 1].copy()]


def planes_to_rgb(planes: list[np.ndarray], height: int, width: int) -> np.ndarray:
    """Inverse of `rgb_to_planes` (chroma upsampled bilinearly), cropped to (height, width).

    Returns
    -------
    ndarray of shape (height, width, 3), uint8
    """
    import cv2

    y = planes[0]
    hp, wp = y.shape
    cb = cv2.resize(planes[1], (wp, hp), interpolation=cv2.INTER_LINEAR)
    cr = cv2.resize(planes[2], (wp, hp), interpolation=cv2.INTER_LINEAR)
    ycc = np.stack([y, cb - 128.0, cr - 128.0], axis=-1)
    rgb = ycc[:height, :width] @ _YCC_TO_RGB.T.astype(np.float32)
    return np.clip(rgb + 0.5, 0, 255).astype(np.uint8)


def pad_outside(plane: np.ndarray, inside: np.ndarray, *, fill: float = 128.0) -> np.ndarray:
    """Pad the pixels of an arbitrarily shaped region for cheap 8 x 8 DCT coding.

    Low-pass extrapolation padding of MPEG-4 Visual's shape-adaptive texture
    coding (ISO/IEC 14496-2, 7.6.1; Kaup [3]_): in every 8 x 8 block that holds
    pixels of the region, the others take the mean of those, then four passes
    replace each of them by the average of its four neighbours in the block
    (edge-replicated), so the block carries no step at the region's edge. Blocks
    outside the region become `fill` (the coder's flat prediction: all-zero levels).

    Parameters
    ----------
    plane : ndarray of shape (H, W), sides multiples of 8
    inside : ndarray of shape (H, W), bool
        The region the decoder will show.
    fill : float, default 128

    Returns
    -------
    ndarray of shape (H, W), float32
    """
    h, w = plane.shape
    b = plane.reshape(h // 8, 8, w // 8, 8).transpose(0, 2, 1, 3).astype(np.float32)
    m = inside.reshape(h // 8, 8, w // 8, 8).transpose(0, 2, 1, 3)
    count = m.sum(axis=(2, 3))
    mean = np.where(count > 0, (b * m).sum(axis=(2, 3)) / np.maximum(count, 1), fill)
    out = np.where(m, b, mean[..., None, None]).astype(np.float32)
    for _ in range(4):
        e = np.pad(out, ((0, 0), (0, 0), (1, 1), (1, 1)), mode="edge")
        avg = 0.25 * (e[..., :-2, 1:-1] + e[..., 2:, 1:-1] + e[..., 1:-1, :-2] + e[..., 1:-1, 2:])
        out = np.where(m, out, avg)
    out[count == 0] = fill
    return out.transpose(0, 2, 1, 3).reshape(h, w)


def forward_dct(plane: np.ndarray) -> np.ndarray:
    """Orthonormal 8 x 8 block DCT-II of a plane whose sides are multiples of 8.

    Returns
    -------
    ndarray of shape (H / 8, W / 8, 8, 8), float32
    """
    from scipy.fft import dctn

    h, w = plane.shape
    blocks = plane.reshape(h // 8, 8, w // 8, 8).transpose(0, 2, 1, 3)
    return dctn(blocks, axes=(2, 3), norm="ortho").astype(np.float32)


def inverse_dct(coeffs: np.ndarray) -> np.ndarray:
    """Inverse of `forward_dct`: blocks (H / 8, W / 8, 8, 8) back to an (H, W) plane."""
    from scipy.fft import idctn

    nby, nbx = coeffs.shape[:2]
    blocks = idctn(coeffs, axes=(2, 3), norm="ortho")
    return blocks.transpose(0, 2, 1, 3).reshape(nby * 8, nbx * 8).astype(np.float32)


def quantize(coeffs: np.ndarray, step: float) -> np.ndarray:
    """Dead-zone uniform quantizer: ``sign(c) floor(|c| / step + 1/3)``, int32 levels."""
    return (np.sign(coeffs) * np.floor(np.abs(coeffs) / step + _DEAD_ZONE)).astype(np.int32)


def dequantize(levels: np.ndarray, step: float) -> np.ndarray:
    """Reconstruction ``level * step`` (float32)."""
    return (levels * np.float32(step)).astype(np.float32)


def _zigzag(values: np.ndarray) -> np.ndarray:
    v = values.astype(np.int64)
    return np.where(v >= 0, 2 * v, -2 * v - 1).astype(np.uint32)


def _unzigzag(values: np.ndarray) -> np.ndarray:
    v = values.astype(np.int64)
    return np.where(v % 2 == 0, v // 2, -(v + 1) // 2).astype(np.int32)


def pack_integers(values: np.ndarray) -> bytes:
    """Signed integers (|v| < 32768) to LZMA-compressed bytes (zig-zag folded uint16)."""
    folded = _zigzag(np.asarray(values).ravel())
    if folded.size and int(folded.max()) > 0xFFFF:
        raise ValueError("integer values beyond 16 bits cannot be packed")
    return lzma.compress(
        folded.astype("<u2").tobytes(), format=lzma.FORMAT_RAW, filters=_LZMA_FILTERS
    )


def unpack_integers(data: bytes, count: int) -> np.ndarray:
    """Inverse of `pack_integers` for `count` values (int32)."""
    try:
        raw = lzma.decompress(data, format=lzma.FORMAT_RAW, filters=_LZMA_FILTERS)
    except lzma.LZMAError as err:
        raise ValueError(f"corrupt compressed data: {err}") from None
    folded = np.frombuffer(raw, "<u2")
    if folded.size != count:
        raise ValueError(f"corrupt compressed data: expected {count} values, got {folded.size}")
    return _unzigzag(folded)


def _level_contexts(shapes: list[tuple[int, int]]) -> np.ndarray:
    """Context of every packed level: plane kind (luma, chroma) x coefficient position."""
    out = []
    for p, (h, w) in enumerate(shapes):
        kind = 0 if p == 0 else 1
        out.append(np.repeat(kind * 64 + np.arange(64), (h // 8) * (w // 8)))
    return np.concatenate(out) if out else np.zeros(0, np.int64)


LEVEL_CONTEXTS = 128


def pack_levels(levels: list[np.ndarray], tables=None) -> bytes:
    """Quantized DCT levels of several planes to bytes (see the module notes).

    Frequency-major order, zig-zag folded, range-coded with one adaptive model per
    plane kind and coefficient position (`motion4d.apps.range_coder`); `tables`
    (``range_coder.new_tables(LEVEL_CONTEXTS)``) carry the models from call to call.
    """
    from motion4d.apps.range_coder import range_encode

    flat = np.concatenate([np.moveaxis(lv, (2, 3), (0, 1)).ravel() for lv in levels])
    shapes = [(lv.shape[0] * 8, lv.shape[1] * 8) for lv in levels]
    return range_encode(_zigzag(flat), _level_contexts(shapes), LEVEL_CONTEXTS, tables)


def unpack_levels(data: bytes, shapes: list[tuple[int, int]], tables=None) -> list[np.ndarray]:
    """Inverse of `pack_levels`; `shapes` are the planes' (H, W), `tables` in the same state."""
    from motion4d.apps.range_coder import range_decode

    values = _unzigzag(range_decode(data, _level_contexts(shapes), LEVEL_CONTEXTS, tables))
    out, start = [], 0
    for h, w in shapes:
        n = h * w
        lv = values[start : start + n].reshape(8, 8, h // 8, w // 8)
        out.append(np.ascontiguousarray(np.moveaxis(lv, (0, 1), (2, 3))))
        start += n
    return out


def pack_symbols(values: np.ndarray, contexts: np.ndarray, tables) -> bytes:
    """Signed integers to bytes: zig-zag folded, range-coded with one adaptive model per context.

    For short streams of side information (macroblock modes, motion vectors), where
    LZMA's own overhead would dominate; `tables` (``range_coder.new_tables(n)``)
    carry the models from call to call, as in `pack_levels`.
    """
    from motion4d.apps.range_coder import range_encode

    return range_encode(_zigzag(np.ravel(values)), np.ravel(contexts), len(tables[1]), tables)


def unpack_symbols(data: bytes, contexts: np.ndarray, tables) -> np.ndarray:
    """Inverse of `pack_symbols`: one int32 per context given, tables in the same state."""
    from motion4d.apps.range_coder import range_decode

    return _unzigzag(range_decode(data, np.ravel(contexts), len(tables[1]), tables))


def _entropy(symbols: np.ndarray) -> float:
    """Total bits of a zeroth-order code of `symbols` (count x empirical entropy)."""
    if symbols.size == 0:
        return 0.0
    _, counts = np.unique(symbols, return_counts=True)
    p = counts / symbols.size
    return float(-(counts * np.log2(p)).sum())


def entropy_bits(levels: list[np.ndarray]) -> float:
    """Estimated bits of quantized DCT levels: the entropy per coefficient position.

    The first plane is luma, the others chroma; each kind has one symbol
    distribution per coefficient position (u, v), as an adaptive arithmetic
    coder with one context per position would learn.

    Parameters
    ----------
    levels : list of ndarray of shape (H / 8, W / 8, 8, 8), int

    Returns
    -------
    float
        Bits.
    """
    kinds = [levels[:1], levels[1:]]
    total = 0.0
    for group in kinds:
        if not group:
            continue
        stack = np.concatenate([lv.reshape(-1, 64) for lv in group], axis=0)
        total += sum(_entropy(stack[:, k]) for k in range(64))
    return total


def symbol_bits(values: np.ndarray) -> float:
    """Estimated bits of a stream of integer symbols (zeroth-order entropy x count)."""
    return _entropy(np.asarray(values).ravel())


def psnr(reference: np.ndarray, decoded: np.ndarray) -> float:
    """Peak signal-to-noise ratio (dB) of two uint8 images, peak 255 (inf when equal)."""
    mse = float(np.mean((reference.astype(np.float64) - decoded.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(255.0**2 / mse)
