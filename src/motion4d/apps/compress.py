"""Motion-compensated video coding: block motion vectors or layered sprites, DCT residuals.

What motion buys a coder. A frame is predicted, the prediction error (the
residual) is transform-coded (`motion4d.apps.transform_coding`), and the
decoder adds the decoded residual to the same prediction. Four predictions,
the registry `PREDICTIONS`:

``blocks``
    Block motion compensation as in MPEG / H.26x (Jain & Jain [1]_): one
    motion vector per 16 x 16 macroblock from `motion4d.flow.flow_block_matching`
    (exhaustive SSD search, parabolic sub-pixel peak) sampled at the block
    centres and rounded to half a pixel; the block is predicted from the
    previously *decoded* frame at the displaced, bilinearly interpolated
    position (closed loop, so encoder and decoder never drift). The zero vector
    is kept where it predicts the block at least as well. An intra frame every
    `gop` frames.
``sprites``
    The layered representation of Wang & Adelson [2]_: every `gop` frames are
    segmented into motion layers (`motion4d.segment.video.segment_video`), each
    layer's appearance (a sprite on a reference canvas), opacity mask and
    per-frame affine transform are fitted by `motion4d.segment.sprites.fit_sprites`;
    the sprites are intra-coded once per group where a frame shows them (the
    rest of each canvas padded, `pad_outside`), the masks stored and the
    transforms coded as sprite trajectories (the canvas corners in every frame,
    1/16 pixel, as MPEG-4 Visual's sprite warping points), and every frame is
    predicted by composing the decoded sprites; each macroblock then keeps the
    sprites or takes a block motion vector from the previous decoded frame,
    whichever predicts it better (MPEG-4's global motion compensation,
    ``mcsel``): after the stream's first frame the sprites never predict a
    block worse than ``blocks`` would.
``difference``
    Frame differencing: the previous decoded frame (zero motion).
``none``
    No prediction: every frame intra-coded.

File format (version `CODEC_VERSION`): ``M4DCODEC``, a little-endian uint16
version, a uint32 length and a JSON header, then records: one kind byte
(``I`` intra, ``P`` motion-compensated, ``D`` difference, ``S`` sprite group,
``R`` sprite-predicted residual: macroblock modes, vectors, levels; ``E`` end),
a part count byte and length-prefixed parts. The range coder's adaptive models
carry over from record to record, so decoding is sequential. `decompress_video`
streams frames back.

References
----------
.. [1] J. R. Jain, A. K. Jain, "Displacement measurement and its application in
   interframe image coding", IEEE Transactions on Communications 29(12), 1981.
.. [2] J. Y. A. Wang, E. H. Adelson, "Representing moving images with layers",
   IEEE Transactions on Image Processing 3(5), 1994.
"""

from __future__ import annotations

import json
import lzma
import os
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from motion4d._registry import Registry
from motion4d._validate import check_choice, check_int, check_positive
from motion4d.apps.range_coder import new_tables
from motion4d.apps.transform_coding import (
    LEVEL_CONTEXTS,
    MACROBLOCK,
    dequantize,
    entropy_bits,
    forward_dct,
    inverse_dct,
    pack_integers,
    pack_levels,
    pack_symbols,
    pad_outside,
    planes_to_rgb,
    psnr,
    quantize,
    rgb_to_planes,
    symbol_bits,
    unpack_integers,
    unpack_levels,
    unpack_symbols,
)
from motion4d.io.atomic import atomic_path

__all__ = [
    "CODEC_VERSION",
    "PREDICTIONS",
    "CompressionResult",
    "FrameStats",
    "block_motion",
    "compress_video",
    "decompress_video",
    "motion_compensate",
    "read_codec_header",
    "stream_breakdown",
]

CODEC_VERSION = 3
_TRAJECTORY_UNIT = 16  # sprite trajectories in 1/16 pixel
_MAGIC = b"M4DCODEC"
_SIDE_CONTEXTS = 3  # macroblock modes, vector dx, vector dy
_SPRITE_PARTS = ("sprite_meta", "sprite_transforms", "sprite_masks", "sprite_textures")
_DEFAULT_GOP = {"blocks": 30, "difference": 30, "none": 1, "sprites": 16}


@dataclass(frozen=True)
class FrameStats:
    """Coding statistics of one frame.

    Attributes
    ----------
    index : int
    kind : str
        Record kind: ``I``, ``P``, ``D`` or ``R`` (see the module notes).
    residual_energy : float
        Mean squared luma residual before quantization (intensity units^2).
    bits : float
        Estimated bits (entropy of the quantized levels and motion vectors; the
        sprite group's side information is counted on its first frame).
    bytes : int
        Bytes written for the frame (its record, and the sprite group's).
    psnr : float
        PSNR (dB) of the decoded RGB frame.
    """

    index: int
    kind: str
    residual_energy: float
    bits: float
    bytes: int
    psnr: float


@dataclass(frozen=True)
class CompressionResult:
    """Summary of `compress_video`.

    Attributes
    ----------
    path : Path
    mode : str
    width, height, num_frames : int
    bytes : int
        File size.
    bits : float
        Sum of the frames' estimated bits.
    psnr : float
        Mean PSNR of the decoded frames (RGB, dB).
    residual_energy : float
        Mean luma residual energy of the predicted frames (of all frames for ``none``).
    frames : tuple of FrameStats
    """

    path: Path
    mode: str
    width: int
    height: int
    num_frames: int
    bytes: int
    bits: float
    psnr: float
    residual_energy: float
    frames: tuple

    @property
    def bits_per_pixel(self) -> float:
        """File bits per pixel."""
        return 8.0 * self.bytes / (self.width * self.height * self.num_frames)


def motion_compensate(plane: np.ndarray, vectors: np.ndarray, block_size: int) -> np.ndarray:
    """Predict a plane from a reference displaced by one vector per block.

    ``out(x) = plane(x + d_b)`` for every pixel x of block b, bilinear, with
    replicated borders.

    Parameters
    ----------
    plane : ndarray of shape (H, W), float32
    vectors : ndarray of shape (H / block_size, W / block_size, 2)
        (dx, dy) per block.
    block_size : int

    Returns
    -------
    ndarray of shape (H, W), float32
    """
    import cv2

    h, w = plane.shape
    field = np.repeat(np.repeat(vectors, block_size, axis=0), block_size, axis=1)
    gy, gx = np.mgrid[0:h, 0:w].astype(np.float32)
    return cv2.remap(
        plane,
        gx + field[..., 0].astype(np.float32),
        gy + field[..., 1].astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )


def _block_sse(residual: np.ndarray, block_size: int) -> np.ndarray:
    h, w = residual.shape
    r = residual.reshape(h // block_size, block_size, w // block_size, block_size)
    return (r.astype(np.float64) ** 2).sum(axis=(1, 3))


def block_motion(
    current: np.ndarray, reference: np.ndarray, *, search_radius: int = 7
) -> np.ndarray:
    """Half-pel motion vector of every 16 x 16 block of `current` into `reference`.

    SSD block matching (`motion4d.flow.flow_block_matching`, a 17 x 17 window,
    parabolic sub-pixel refinement) evaluated at the block centres only, rounded
    to half a pixel; the zero vector wins where it predicts the block at least as
    well.

    Parameters
    ----------
    current, reference : ndarray of shape (H, W), float32 in [0, 255]
        Luma planes whose sides are multiples of 16.
    search_radius : int, default 7
        Largest displacement searched per axis (pixels).

    Returns
    -------
    ndarray of shape (H / 16, W / 16, 2), float32
        (dx, dy) with ``current(x) ~ reference(x + d)``, multiples of 0.5.
    """
    from motion4d.flow import flow_block_matching

    c = MACROBLOCK // 2
    centres = np.ix_(
        np.arange(c, current.shape[0], MACROBLOCK), np.arange(c, current.shape[1], MACROBLOCK)
    )
    flow = flow_block_matching(
        current / 255.0,
        reference / 255.0,
        metric="ssd",
        block_size=MACROBLOCK + 1,
        search_radius=search_radius,
        points=centres,
    )
    mv = np.round(flow * 2.0) / 2.0
    sse = _block_sse(current - motion_compensate(reference, mv, MACROBLOCK), MACROBLOCK)
    zero = _block_sse(current - reference, MACROBLOCK)
    mv[zero <= sse] = 0.0
    return mv.astype(np.float32)


def _compensate_planes(reference: list[np.ndarray], mv: np.ndarray) -> list[np.ndarray]:
    return [motion_compensate(reference[0], mv, MACROBLOCK)] + [
        motion_compensate(p, mv / 2.0, MACROBLOCK // 2) for p in reference[1:]
    ]


def _code(planes, prediction, step):
    """Quantized DCT levels of planes - prediction and the decoded planes."""
    levels, decoded = [], []
    for p, q in zip(planes, prediction, strict=True):
        lv = quantize(forward_dct(p - q), step)
        levels.append(lv)
        decoded.append(np.clip(q + inverse_dct(dequantize(lv, step)), 0.0, 255.0))
    return levels, decoded


def _decode(levels, prediction, step):
    return [
        np.clip(q + inverse_dct(dequantize(lv, step)), 0.0, 255.0)
        for lv, q in zip(levels, prediction, strict=True)
    ]


def _flat(planes):
    return [np.full_like(p, 128.0) for p in planes]


def _write_record(fh, kind: bytes, parts: list[bytes]) -> int:
    blob = kind + bytes([len(parts)])
    for part in parts:
        blob += struct.pack("<I", len(part)) + part
    fh.write(blob)
    return len(blob)


def _read_exact(fh, n: int, path: str) -> bytes:
    data = fh.read(n)
    if len(data) != n:
        raise ValueError(f"{path!r} is truncated")
    return data


def _read_record(fh, path: str) -> tuple[bytes, list[bytes]]:
    head = _read_exact(fh, 2, path)
    parts = []
    for _ in range(head[1]):
        (n,) = struct.unpack("<I", _read_exact(fh, 4, path))
        parts.append(_read_exact(fh, n, path))
    return head[:1], parts


# ---------------------------------------------------------------- sprite groups


def _fit_group(chunk: np.ndarray, sprite: dict) -> object:
    """Segment a group of frames into motion layers and fit their sprites."""
    from motion4d.io import resize_images
    from motion4d.segment.sprites import fit_sprites
    from motion4d.segment.video import segment_video

    seg = segment_video(
        chunk,
        method=sprite["method"],
        num_layers=sprite["num_layers"],
        flow_method=sprite["flow_method"],
    )
    h, w = chunk.shape[1:3]
    flows = seg.flows
    if flows.shape[1:3] != (h, w):
        sh, sw = flows.shape[1:3]
        flows = resize_images(flows, (h, w)) * np.array([w / sw, h / sh], np.float32)
    labels = seg.labels.copy()
    if labels.max() < 0:
        labels[:] = 0
    return fit_sprites(chunk, labels, flows, num_iter=3)


def _sprite_side_info(model, step: float, size: tuple[int, int], tables):
    """Encode a sprite model; returns (parts, bits, decoded predictions (T, H, W, 3) uint8).

    Each sprite's texture is coded only where a composed frame shows it
    (`canvas_visibility`); the rest of its canvas is padded (`pad_outside`) and
    costs next to nothing.
    """
    from motion4d.segment.sprites import canvas_visibility

    num = len(model.appearances)
    canvas = model.masks.shape[1:]
    masks = model.masks >= 0.5
    masks[model.order[0]] = True
    meta = {"layers": num, "order": list(map(int, model.order)), "margin": int(model.margin)}
    meta["step"] = step
    meta.update({"canvas": list(map(int, canvas)), "frames": int(model.transforms.shape[1])})
    coded, transforms = _pack_trajectories(model.transforms, canvas, int(model.margin))
    seen = masks & canvas_visibility(
        masks.astype(np.float32), transforms, model.order, meta["margin"], size
    )
    app8 = (np.clip(model.appearances, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    levels, decoded = [], []
    for layer in range(num):
        planes = rgb_to_planes(app8[layer])
        hp, wp = planes[0].shape
        inside = np.zeros((hp, wp), bool)
        inside[: canvas[0], : canvas[1]] = seen[layer]
        chroma = inside.reshape(hp // 2, 2, wp // 2, 2).any(axis=(1, 3))
        planes = [pad_outside(p, m) for p, m in zip(planes, (inside, chroma, chroma), strict=True)]
        lv, dec = _code(planes, _flat(planes), step)
        levels += lv
        decoded.append(planes_to_rgb(dec, *canvas))
    parts = [
        json.dumps(meta).encode(),
        coded,
        lzma.compress(np.packbits(masks).tobytes()),
        pack_levels(levels, tables),
    ]
    bits = entropy_bits(levels) + 8.0 * sum(len(p) for p in parts[:3])
    pred = _compose(np.stack(decoded), masks, transforms, meta, size)
    return parts, bits, pred


def _canvas_corners(canvas: tuple[int, int], margin: int) -> np.ndarray:
    """The canvas corners in frame-0 coordinates (the domain of the layer transforms)."""
    hc, wc = canvas
    return np.array([[0.0, 0.0], [wc, 0.0], [0.0, hc], [wc, hc]]) - margin


def _corners_to_transforms(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Homographies (L, T, 3, 3) mapping `corners` (4, 2) onto `points` (L, T, 4, 2)."""
    import cv2

    src = corners.astype(np.float32)
    out = np.empty((*points.shape[:2], 3, 3))
    for idx in np.ndindex(*points.shape[:2]):
        out[idx] = cv2.getPerspectiveTransform(src, points[idx].astype(np.float32))
    return out


def _pack_trajectories(transforms, canvas, margin) -> tuple[bytes, np.ndarray]:
    """Sprite trajectories: the positions of the canvas corners in every frame, 1/16 pixel.

    As MPEG-4 Visual codes the warping of a sprite by the trajectories of its
    reference points (ISO/IEC 14496-2, sprite coding) rather than by the
    transform's entries: each layer's four canvas corners, mapped into every frame,
    are rounded to 1/16 pixel relative to their frame-0 position, differenced over
    time and packed (`pack_integers`). Returns the bytes and the decoded transforms
    (the encoder predicts with those, as the decoder will).
    """
    tr = np.asarray(transforms, np.float64)
    corners = _canvas_corners(canvas, margin)
    h = np.einsum("ltij,kj->ltki", tr, np.c_[corners, np.ones(4)])
    q = np.round((h[..., :2] / h[..., 2:3] - corners) * _TRAJECTORY_UNIT).astype(np.int64)
    decoded = q / _TRAJECTORY_UNIT + corners
    return pack_integers(np.diff(q, axis=1, prepend=0)), _corners_to_transforms(decoded, corners)


def _unpack_trajectories(data, num, frames, canvas, margin) -> np.ndarray:
    corners = _canvas_corners(canvas, margin)
    deltas = unpack_integers(data, num * frames * 8).reshape(num, frames, 4, 2)
    return _corners_to_transforms(np.cumsum(deltas, axis=1) / _TRAJECTORY_UNIT + corners, corners)


def _compose(app8, masks, transforms, meta, size) -> np.ndarray:
    from motion4d.segment.sprites import compose_sprites

    frames, _ = compose_sprites(
        app8.astype(np.float32) / 255.0,
        masks.astype(np.float32),
        transforms.astype(np.float64),
        tuple(meta["order"]),
        meta["margin"],
        size,
    )
    return (np.clip(frames, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def _read_sprite_group(parts: list[bytes], size: tuple[int, int], tables) -> np.ndarray:
    meta = json.loads(parts[0])
    step = float(meta["step"])
    num, (hc, wc), nt = meta["layers"], meta["canvas"], meta["frames"]
    transforms = _unpack_trajectories(parts[1], num, nt, (hc, wc), int(meta["margin"]))
    bits = np.unpackbits(np.frombuffer(lzma.decompress(parts[2]), np.uint8))
    masks = bits[: num * hc * wc].reshape(num, hc, wc).astype(bool)
    probe = rgb_to_planes(np.zeros((hc, wc, 3), np.uint8))
    shapes = [p.shape for p in probe] * num
    levels = unpack_levels(parts[3], shapes, tables)
    app = np.stack(
        [
            planes_to_rgb(_decode(levels[3 * k : 3 * k + 3], _flat(probe), step), hc, wc)
            for k in range(num)
        ]
    )
    return _compose(app, masks, transforms, meta, size)


# ---------------------------------------------------------------- encoder


def compress_video(
    frames: Iterable[np.ndarray],
    path: str | os.PathLike[str],
    *,
    mode: str = "blocks",
    quant_step: float = 8.0,
    gop: int | None = None,
    fps: float = 25.0,
    search_radius: int = 7,
    num_layers: int | None = None,
    segment_method: str = "layers",
    flow_method: str | None = None,
    sprite_quant_step: float | None = None,
    progress: Callable[[Iterable], Iterable] | None = None,
) -> CompressionResult:
    """Encode a video with a motion-compensated predictor and DCT-coded residuals.

    Frames are read one at a time (``blocks``, ``difference``, ``none`` keep only
    the previous decoded frame; ``sprites`` keeps one group of `gop` frames).

    Parameters
    ----------
    frames : iterable of ndarray of shape (H, W, 3), uint8
        At least two frames of one size.
    path : path-like
        Output file, written atomically.
    mode : str, default "blocks"
        A key of `PREDICTIONS`.
    quant_step : float, default 8
        Quantizer step of the DCT coefficients (intensity units); larger is
        smaller and worse.
    gop : int, optional
        Intra period (``blocks``, ``difference``; default 30) or sprite group
        length (``sprites``; default 16).
    fps : float, default 25
        Stored for the decoder.
    search_radius : int, default 7
        Block-matching search range (pixels).
    num_layers : int, optional
        Motion layers of each sprite group (found automatically by default).
    segment_method : str, default "layers"
        `motion4d.segment.video.VIDEO_METHODS` key for the sprite layers (the
        Wang-Adelson motion layers by default).
    flow_method : str, optional
        `motion4d.flow.METHODS` key of the flow behind the layers (its default
        when None).
    sprite_quant_step : float, optional
        Quantizer step of the sprites, coded once per group and seen in every
        frame of it (``quant_step / 2`` by default).
    progress : callable, optional
        Wraps the frame iterable (a progress bar).

    Returns
    -------
    CompressionResult

    Raises
    ------
    ValueError
        Unknown mode, bad parameters, fewer than two frames, frames of changing
        size or not RGB.
    """
    mode = check_choice(mode, PREDICTIONS.names(), "mode")
    grouped = PREDICTIONS.get(mode).meta["grouped"]
    step = check_positive(quant_step, "quant_step")
    gop = check_int(gop if gop is not None else _DEFAULT_GOP[mode], "gop", minimum=1)
    search_radius = check_int(search_radius, "search_radius", minimum=0)
    check_positive(fps, "fps")
    sprite = {
        "step": check_positive(sprite_quant_step or step / 2.0, "sprite_quant_step"),
        "num_layers": num_layers,
        "method": segment_method,
        "flow_method": flow_method,
        "search_radius": search_radius,
    }
    stats: list[FrameStats] = []
    state: dict = {
        "ref": None,
        "count": 0,
        "group": [],
        "tables": new_tables(LEVEL_CONTEXTS),
        "side": new_tables(_SIDE_CONTEXTS),
    }
    header = {"mode": mode, "quant_step": step, "gop": gop, "fps": fps}
    source = progress(frames) if progress is not None else frames
    with atomic_path(path, "compressed video") as tmp, open(tmp, "wb") as fh:
        shape = None
        for frame in source:
            arr = np.asarray(frame)
            if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
                raise ValueError(f"frames must be uint8 RGB (H, W, 3); got {arr.dtype} {arr.shape}")
            if shape is None:
                shape = arr.shape
                header.update(width=int(arr.shape[1]), height=int(arr.shape[0]))
                text = json.dumps(header).encode()
                fh.write(_MAGIC + struct.pack("<HI", CODEC_VERSION, len(text)) + text)
            elif arr.shape != shape:
                raise ValueError(
                    f"frame {state['count']} has shape {arr.shape}; the first had {shape}"
                )
            if grouped:
                if not state["group"]:
                    state["group_start"] = state["count"]
                state["group"].append(arr)
                if len(state["group"]) == gop:
                    stats += _encode_group(fh, state, step, sprite)
            else:
                stats.append(_encode_frame(fh, arr, state, mode, step, gop, search_radius))
            state["count"] += 1
        if state["count"] < 2:
            raise ValueError(
                f"the video has {state['count']} frame(s); compression needs at least 2"
            )
        if state["group"]:
            stats += _encode_group(fh, state, step, sprite)
        _write_record(fh, b"E", [struct.pack("<I", state["count"])])
    size = Path(path).stat().st_size
    predicted = [s.residual_energy for s in stats if s.kind != "I" or mode == "none"]
    return CompressionResult(
        Path(path),
        mode,
        header["width"],
        header["height"],
        state["count"],
        size,
        float(sum(s.bits for s in stats)),
        float(np.mean([s.psnr for s in stats])),
        float(np.mean(predicted)) if predicted else float("nan"),
        tuple(stats),
    )


def _energy(planes, prediction, height, width) -> float:
    return float(np.mean((planes[0] - prediction[0])[:height, :width].astype(np.float64) ** 2))


def _predict_intra(planes, ref, search_radius):
    """No prediction (mid-grey): an intra frame."""
    return "I", _flat(planes), [], 0.0


def _predict_difference(planes, ref, search_radius):
    """The previous decoded frame."""
    return "D", ref, [], 0.0


def _predict_blocks(planes, ref, search_radius):
    """Block motion compensation from the previous decoded frame."""
    mv = block_motion(planes[0], ref[0], search_radius=search_radius)
    half = np.round(mv * 2).astype(np.int32)
    return "P", _compensate_planes(ref, mv), [pack_integers(half)], symbol_bits(half)


def _encode_frame(fh, frame, state, mode, step, gop, search_radius) -> FrameStats:
    h, w = frame.shape[:2]
    planes = rgb_to_planes(frame)
    index, ref = state["count"], state["ref"]
    predictor = PREDICTIONS.get(mode).function
    if ref is None or index % gop == 0:
        predictor = _predict_intra
    kind, pred, head, mv_bits = predictor(planes, ref, search_radius)
    levels, decoded = _code(planes, pred, step)
    nbytes = _write_record(fh, kind.encode(), [*head, pack_levels(levels, state["tables"])])
    state["ref"] = decoded
    return FrameStats(
        index,
        kind,
        _energy(planes, pred, h, w),
        entropy_bits(levels) + mv_bits,
        nbytes,
        psnr(frame, planes_to_rgb(decoded, h, w)),
    )


def _mix_blocks(sprite_pred, motion_pred, modes):
    """Planes that take macroblock b from `motion_pred` where ``modes[b] == 1``."""
    out = []
    for a, b in zip(sprite_pred, motion_pred, strict=True):
        size = MACROBLOCK * a.shape[0] // sprite_pred[0].shape[0]
        sel = np.repeat(np.repeat(modes == 1, size, axis=0), size, axis=1)
        out.append(np.where(sel, b, a))
    return out


def _select_blocks(planes, sprite_pred, state, search_radius):
    """Per macroblock, the sprite prediction or block motion compensation (MPEG-4 ``mcsel``).

    As MPEG-4 Visual's global motion compensation lets every macroblock choose
    between the sprite-warped prediction and a local motion vector, each 16 x 16
    block takes whichever of the composed sprites and `block_motion` from the
    previous decoded frame ``state["ref"]`` leaves the smaller luma SSE (the sprites
    where there is no previous frame). Returns the prediction, the record parts (the
    modes, then the half-pel vectors of the motion-compensated blocks, range-coded
    with the adaptive models ``state["side"]``) and their estimated bits.
    """
    ref = state["ref"]
    nb = (planes[0].shape[0] // MACROBLOCK, planes[0].shape[1] // MACROBLOCK)
    modes = np.zeros(nb, np.int32)
    half = np.zeros((0, 2), np.int32)
    pred = sprite_pred
    if ref is not None:
        mv = block_motion(planes[0], ref[0], search_radius=search_radius)
        motion = _compensate_planes(ref, mv)
        sse_sprite = _block_sse(planes[0] - sprite_pred[0], MACROBLOCK)
        modes[_block_sse(planes[0] - motion[0], MACROBLOCK) < sse_sprite] = 1
        half = np.round(mv[modes == 1] * 2).astype(np.int32)
        pred = _mix_blocks(sprite_pred, motion, modes)
    head = [
        pack_symbols(modes, np.zeros(modes.size, np.int64), state["side"]),
        pack_symbols(half, _vector_contexts(len(half)), state["side"]),
    ]
    return pred, head, symbol_bits(modes) + symbol_bits(half)


def _vector_contexts(count: int) -> np.ndarray:
    """Contexts of `count` (dx, dy) vectors in the side-information models: 1 for dx, 2 for dy."""
    return np.tile(np.array([1, 2], np.int64), count)


def _encode_group(fh, state, step, sprite) -> list[FrameStats]:
    chunk = np.stack(state["group"])
    state["group"] = []
    start = state["group_start"]
    h, w = chunk.shape[1:3]
    if len(chunk) == 1:
        planes = rgb_to_planes(chunk[0])
        levels, decoded = _code(planes, _flat(planes), step)
        nbytes = _write_record(fh, b"I", [pack_levels(levels, state["tables"])])
        state["ref"] = decoded
        energy = _energy(planes, _flat(planes), h, w)
        return [
            FrameStats(
                start,
                "I",
                energy,
                entropy_bits(levels),
                nbytes,
                psnr(chunk[0], planes_to_rgb(decoded, h, w)),
            )
        ]
    model = _fit_group(chunk, sprite)
    parts, side_bits, prediction = _sprite_side_info(model, sprite["step"], (h, w), state["tables"])
    side_bytes = _write_record(fh, b"S", parts)
    out = []
    for k, frame in enumerate(chunk):
        planes = rgb_to_planes(frame)
        pred, head, mode_bits = _select_blocks(
            planes, rgb_to_planes(prediction[k]), state, sprite["search_radius"]
        )
        levels, decoded = _code(planes, pred, step)
        nbytes = _write_record(fh, b"R", [*head, pack_levels(levels, state["tables"])])
        state["ref"] = decoded
        extra_bits = mode_bits + (side_bits if k == 0 else 0.0)
        extra_bytes = side_bytes if k == 0 else 0
        out.append(
            FrameStats(
                start + k,
                "R",
                _energy(planes, pred, h, w),
                entropy_bits(levels) + extra_bits,
                nbytes + extra_bytes,
                psnr(frame, planes_to_rgb(decoded, h, w)),
            )
        )
    return out


PREDICTIONS = Registry("prediction")
PREDICTIONS.register(
    "blocks", _predict_blocks, summary="16x16 block motion vectors (MPEG-style)", grouped=False
)
PREDICTIONS.register(
    "sprites", _encode_group, summary="layered sprites + affine transforms", grouped=True
)
PREDICTIONS.register(
    "difference", _predict_difference, summary="previous frame, zero motion", grouped=False
)
PREDICTIONS.register(
    "none", _predict_intra, summary="no prediction: every frame intra-coded", grouped=False
)

# ---------------------------------------------------------------- decoder


def read_codec_header(path: str | os.PathLike[str]) -> dict:
    """Header of a compressed video (mode, quant_step, gop, fps, width, height).

    Raises
    ------
    ValueError
        Not a motion4d compressed video, or written by another codec version.
    """
    with open(path, "rb") as fh:
        return _read_header(fh, str(path))


def _read_header(fh, path: str) -> dict:
    magic = fh.read(len(_MAGIC))
    if magic != _MAGIC:
        raise ValueError(f"{path!r} is not a motion4d compressed video")
    version, n = struct.unpack("<HI", _read_exact(fh, 6, path))
    if version != CODEC_VERSION:
        raise ValueError(
            f"{path!r} was written by codec version {version}; this motion4d reads version "
            f"{CODEC_VERSION}"
        )
    try:
        return json.loads(_read_exact(fh, n, path))
    except json.JSONDecodeError:
        raise ValueError(f"{path!r} has a corrupt header") from None


def _sprite_blocks(parts, sprite_pred, ref, side):
    """Decoder side of `_select_blocks`."""
    nb = (sprite_pred[0].shape[0] // MACROBLOCK, sprite_pred[0].shape[1] // MACROBLOCK)
    modes = unpack_symbols(parts[0], np.zeros(nb[0] * nb[1], np.int64), side).reshape(nb)
    count = int((modes == 1).sum())
    half = unpack_symbols(parts[1], _vector_contexts(count), side)
    if not modes.any():
        return sprite_pred
    if ref is None or modes.min() < 0 or modes.max() > 1:
        raise ValueError("bad macroblock modes")
    mv = np.zeros((*nb, 2), np.float32)
    mv[modes == 1] = half.reshape(-1, 2) / 2.0
    return _mix_blocks(sprite_pred, _compensate_planes(ref, mv), modes)


def stream_breakdown(path: str | os.PathLike[str]) -> dict[str, int]:
    """Bytes of a compressed video by what they code.

    Keys: ``header``, the record kinds (``I``, ``P``, ``D``, ``R``, ``E``: whole
    records), and the parts of the sprite groups: ``sprite_meta``,
    ``sprite_transforms`` (trajectories), ``sprite_masks``, ``sprite_textures``
    (each with its length prefix; a group record's two-byte head under ``S``).
    The values sum to the file size.

    Raises
    ------
    ValueError
        As `read_codec_header`, or a truncated file.
    """
    name = str(path)
    out: dict[str, int] = {}
    with open(path, "rb") as fh:
        _read_header(fh, name)
        out["header"] = fh.tell()
        while True:
            kind, parts = _read_record(fh, name)
            key = kind.decode("latin-1")
            sizes = [4 + len(p) for p in parts]
            if kind == b"S" and len(parts) == 4:
                for part, n in zip(_SPRITE_PARTS, sizes, strict=True):
                    out[part] = out.get(part, 0) + n
                sizes = []
            out[key] = out.get(key, 0) + 2 + sum(sizes)
            if kind == b"E":
                return out


def decompress_video(path: str | os.PathLike[str]) -> Iterator[np.ndarray]:
    """Decode a file of `compress_video`, yielding uint8 RGB frames one at a time.

    Raises
    ------
    ValueError
        Not a motion4d compressed video, another codec version, a truncated or
        corrupt file.
    """
    name = str(path)
    with open(path, "rb") as fh:
        head = _read_header(fh, name)
        h, w, step = int(head["height"]), int(head["width"]), float(head["quant_step"])
        probe = rgb_to_planes(np.zeros((h, w, 3), np.uint8))
        shapes = [p.shape for p in probe]
        ref, sprites, k = None, None, 0
        tables, side = new_tables(LEVEL_CONTEXTS), new_tables(_SIDE_CONTEXTS)
        while True:
            kind, parts = _read_record(fh, name)
            if kind == b"E":
                return
            if kind == b"S":
                try:
                    sprites, k = _read_sprite_group(parts, (h, w), tables), 0
                except (lzma.LZMAError, KeyError, IndexError, TypeError, json.JSONDecodeError):
                    raise ValueError(f"{name!r} is corrupt: bad sprite group") from None
                continue
            if kind == b"I":
                pred = _flat(probe)
            elif kind == b"D" and ref is not None:
                pred = ref
            elif kind == b"P" and ref is not None:
                nb = (shapes[0][0] // MACROBLOCK, shapes[0][1] // MACROBLOCK)
                mv = unpack_integers(parts[0], nb[0] * nb[1] * 2).reshape(*nb, 2) / 2.0
                pred = _compensate_planes(ref, mv.astype(np.float32))
            elif kind == b"R" and sprites is not None and k < len(sprites):
                try:
                    pred = _sprite_blocks(parts, rgb_to_planes(sprites[k]), ref, side)
                    k += 1
                except (ValueError, IndexError):
                    raise ValueError(f"{name!r} is corrupt: bad sprite-predicted frame") from None
            else:
                raise ValueError(f"{name!r} is corrupt: unexpected record {kind!r}")
            ref = _decode(unpack_levels(parts[-1], shapes, tables), pred, step)
            yield planes_to_rgb(ref, h, w)
