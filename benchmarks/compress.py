"""Motion-compensated compression: what motion buys a coder, against libx264.

For each clip: our codec (`motion4d.apps.compress`) with no prediction, frame
differencing, 16x16 block motion vectors and (synthetic layered videos)
layered sprites, all with the same DCT residual coder at one quantizer step:
luma residual energy of the predicted frames, estimated bits (entropy of the
quantized levels and vectors), file bytes, RGB PSNR and luma PSNR (BT.601 Y
of the decoded RGB, the same conversion for every coder: RGB PSNR of colour
noise textures is capped near 35 dB by the 4:2:0 chroma of both coders). In
the same run, libx264 through PyAV (raw H.264 stream, yuv420p, the given
preset, a sweep of ``crf``): its size at our luma PSNR, interpolated in log size. Then x264's own
motion vectors (``flags2=+export_mvs``, frame side data; encoded with one
reference and no B-frames) against ours: per 16x16 partition predicted from the
previous frame, the endpoint difference (pixels) between x264's vector and
`block_motion` of the same frame pair.

Usage::

    python benchmarks/compress.py [--data DIR] [--frames N] [--quant-step Q] [--seeds 0,1]
"""

from __future__ import annotations

import argparse
import io
import itertools
import tempfile
import time
from fractions import Fraction
from pathlib import Path

import numpy as np

from motion4d.apps import block_motion, compress_video, decompress_video, stream_breakdown
from motion4d.apps.transform_coding import rgb_to_planes
from motion4d.io import VideoReader
from motion4d.synth import make_layered_sequence

REPO = Path(__file__).resolve().parents[1]
CRFS = (0, 4, 8, 12, 16, 20, 24, 28, 32, 36, 40, 44, 48)


def x264_encode(frames, *, crf=None, preset="medium", extra=None) -> bytes:
    import av

    buf = io.BytesIO()
    with av.open(buf, "w", format="h264") as container:
        stream = container.add_stream("libx264", rate=Fraction(25))
        stream.width, stream.height = frames[0].shape[1], frames[0].shape[0]
        stream.pix_fmt = "yuv420p"
        opts = {"preset": preset}
        if crf is not None:
            opts["crf"] = str(crf)
        opts.update(extra or {})
        stream.options = opts
        for f in frames:
            for p in stream.encode(av.VideoFrame.from_ndarray(f, format="rgb24")):
                container.mux(p)
        for p in stream.encode():
            container.mux(p)
    return buf.getvalue()


def x264_decode(data: bytes, *, export_mvs=False):
    import av

    with av.open(io.BytesIO(data), format="h264") as container:
        stream = container.streams.video[0]
        if export_mvs:
            stream.codec_context.options = {"flags2": "+export_mvs"}
        for frame in container.decode(stream):
            mvs = None
            if export_mvs:
                sd = frame.side_data.get("MOTION_VECTORS")
                mvs = sd.to_ndarray() if sd is not None else None
            yield frame.to_ndarray(format="rgb24"), mvs


def luma_psnr(frames, decoded) -> float:
    """Mean luma PSNR (BT.601 Y of the RGB frames, the same conversion for every coder)."""
    out = []
    for a, b in zip(frames, decoded, strict=True):
        ya, yb = rgb_to_planes(a)[0], rgb_to_planes(b)[0]
        mse = float(np.mean((ya - yb)[: a.shape[0], : a.shape[1]].astype(np.float64) ** 2))
        out.append(10 * np.log10(255.0**2 / max(mse, 1e-10)))
    return float(np.mean(out))


def x264_curve(frames, preset):
    rows = []
    for crf in CRFS:
        data = x264_encode(frames, crf=crf, preset=preset)
        dec = [f for f, _ in x264_decode(data)]
        rows.append((luma_psnr(frames, dec), len(data)))
    return sorted(rows)


def size_at_psnr(curve, target):
    p = np.array([c[0] for c in curve])
    s = np.log(np.array([c[1] for c in curve], float))
    if target < p.min() or target > p.max():
        return float("nan")
    return float(np.exp(np.interp(target, p, s)))


def compare_mvs(frames, search_radius):
    """Endpoint difference of our 16x16 vectors and x264's, over P partitions of 16x16."""
    data = x264_encode(frames, crf=18, extra={"refs": "1", "bframes": "0", "partitions": "none"})
    diffs = []
    for t, (_, mvs) in enumerate(x264_decode(data, export_mvs=True)):
        if t == 0 or mvs is None:
            continue
        cur = rgb_to_planes(frames[t])[0]
        ref = rgb_to_planes(frames[t - 1])[0]
        ours = block_motion(cur, ref, search_radius=search_radius)
        sel = (mvs["source"] == -1) & (mvs["w"] == 16) & (mvs["h"] == 16)
        m = mvs[sel]
        bx, by = (m["dst_x"] - 8) // 16, (m["dst_y"] - 8) // 16
        ok = (bx >= 0) & (by >= 0) & (bx < ours.shape[1]) & (by < ours.shape[0])
        x264 = np.stack([m["motion_x"], m["motion_y"]], axis=1)[ok] / m["motion_scale"][ok, None]
        diffs.append(np.hypot(*(ours[by[ok], bx[ok]] - x264).T))
    d = np.concatenate(diffs) if diffs else np.zeros(0)
    return (float(np.median(d)), float(np.mean(d <= 1.0)), len(d)) if len(d) else (np.nan,) * 3


SPRITE_PARTS = ("sprite_textures", "sprite_masks", "sprite_transforms", "sprite_meta", "R")


def run_clip(name, frames, modes, args, preset, tmp, breakdown=None):
    """Table rows of one clip; sprite rows add their byte breakdown to `breakdown`.

    ``sprites`` codes the sprite textures at half the quantizer step (the codec's
    default), ``sprites, texture step q`` at the residual's step; ``sprites, one
    group`` fits one sprite model to the whole clip (the codec's default group is 16
    frames).
    """
    out = []
    results = {}
    for mode in modes:
        t0 = time.process_time()
        extra = {}
        if mode.startswith("sprites"):
            extra["flow_method"] = args.sprite_flow
            if mode.endswith("texture step q"):
                extra["sprite_quant_step"] = args.quant_step
            if mode.endswith("one group"):
                extra["gop"] = len(frames)
        res = compress_video(
            frames,
            Path(tmp) / "clip.m4c",
            mode=mode.split(",")[0],
            quant_step=args.quant_step,
            **extra,
        )
        y = luma_psnr(frames, list(decompress_video(res.path)))
        results[mode] = (res, time.process_time() - t0, y)
        if mode.startswith("sprites") and breakdown is not None:
            parts = stream_breakdown(res.path)
            breakdown.append((name, mode, *(parts.get(k, 0) for k in SPRITE_PARTS), res.bytes))
    curve = x264_curve(frames, preset)
    diff_energy = results["difference"][0].residual_energy if "difference" in results else np.nan
    for mode, (res, sec, y) in results.items():
        x = size_at_psnr(curve, y)
        out.append(
            f"| {name} | {mode} | {res.residual_energy:.1f} | "
            f"{res.residual_energy / diff_energy:.3f} | {res.bits / 8 / 1024:.1f} | "
            f"{res.bytes / 1024:.1f} | {res.psnr:.2f} | {y:.2f} | {x / 1024:.1f} | "
            f"{res.bytes / x:.2f} | "
            f"{sec / len(frames):.2f} |"
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=REPO / ".." / "shared" / "data")
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--quant-step", type=float, default=8.0)
    ap.add_argument("--search-radius", type=int, default=7)
    ap.add_argument("--preset", default="medium")
    ap.add_argument(
        "--sprite-flow",
        default=None,
        help="flow behind the sprite layers (default: the codec's own, as the CLI uses)",
    )
    ap.add_argument("--clips", default="realshort.mp4,cup.mp4,vtest_first250.avi,bikes.mp4")
    ap.add_argument("--seeds", default="0,1", help="make_layered_sequence seeds")
    ap.add_argument(
        "--modes",
        default=None,
        help="semicolon-separated rows of the synthetic clips (default: every prediction and "
        "the sprite variants)",
    )
    args = ap.parse_args()
    print(
        f"# Motion-compensated compression (quant step {args.quant_step}, x264 preset "
        f"{args.preset}, {args.frames} frames per clip, sprite flow "
        f"{args.sprite_flow or 'the codec default'})\n"
    )
    print(
        "| clip | prediction | residual energy | vs differencing | est. KiB | file KiB | "
        "RGB PSNR dB | Y PSNR dB | x264 KiB at that Y PSNR | ours / x264 | CPU s / frame |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    mv_rows, parts = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in map(int, filter(None, args.seeds.split(","))):
            seq = make_layered_sequence(height=96, width=128, num_frames=args.frames, rng=seed)
            frames = [(f * 255 + 0.5).astype(np.uint8) for f in seq.frames]
            modes = ["none", "difference", "blocks", "sprites", "sprites, texture step q"]
            if args.frames > 16:
                modes.append("sprites, one group")
            if args.modes:
                modes = [m.strip() for m in args.modes.split(";")]
            for row in run_clip(
                f"synthetic layers (seed {seed})", frames, modes, args, args.preset, tmp, parts
            ):
                print(row, flush=True)
        videos = args.data / "videos"
        for clip in filter(None, args.clips.split(",")):
            path = videos / clip
            if not path.is_file():
                print(f"| {clip} | missing | | | | | | | | | |")
                continue
            frames = list(itertools.islice(VideoReader(path), args.frames))
            h, w = frames[0].shape[:2]
            frames = [f[: h - h % 2, : w - w % 2] for f in frames]
            for row in run_clip(
                clip, frames, ("none", "difference", "blocks"), args, args.preset, tmp
            ):
                print(row, flush=True)
            mv_rows.append((clip, *compare_mvs(frames, args.search_radius)))
    print("\n## Sprite streams by part (bytes)\n")
    print("| clip | prediction | textures | masks | transforms | group header | frames | file |")
    print("|---|---|---|---|---|---|---|---|")
    for row in parts:
        print("| " + " | ".join(map(str, row)) + " |")
    print("\n## Our 16x16 block vectors against x264's (same frame pairs)\n")
    print("| clip | median endpoint difference px | within 1 px | partitions |")
    print("|---|---|---|---|")
    for clip, med, frac, n in mv_rows:
        print(f"| {clip} | {med:.2f} | {frac:.2f} | {n} |")


if __name__ == "__main__":
    main()
