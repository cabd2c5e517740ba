"""Dense motion segmentation benchmark: every method of motion4d.segment.video side by side.

Synthetic suite (motion4d.synth layered videos with exact masks: 2 to 4 layers with
translation, rotation, zoom and affine motions, occlusions, a weakly textured noisy
scene and a large-motion scene) and, when present, the DAVIS 2016 development
sequences in ../shared/data/segmentation (moving object vs background: every
non-background label is foreground; J and F leave out the first and last frames, as
the DAVIS 2016 evaluation does).

Metrics: mean IoU (synthetic: Hungarian matching of layers over the whole video;
DAVIS: J of the foreground mask), boundary F, seconds per frame. The "naive" row is
the floor of the issue (DIS flow, RANSAC homography camera motion, thresholded
residual, largest component). A last table gives the reconstruction RMSE of the
layered sprite model (initial and after EM) built on the default method's labels.

Usage::

    python benchmarks/segmentation.py [--data DIR] [--methods a,b] [--frames N]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from motion4d.io import fit_size, read_image, resize_images
from motion4d.segment.mask_metrics import (
    boundary_f_measure,
    evaluate_masks,
    foreground_mask,
    iou,
)
from motion4d.segment.sprites import fit_sprites
from motion4d.segment.video import VIDEO_METHODS, segment_video
from motion4d.synth import Layer, make_layered_sequence

REPO = Path(__file__).resolve().parents[1]

# Rows that run a registered method with options: the default's own start
# (its k-means layers, merged and grouped, before the MRF).
VARIANTS = {"graphcut-start": ("graphcut", {"refine": False})}


def synthetic_suite(height: int, width: int, num_frames: int) -> dict[str, tuple]:
    """Named scenes -> (frames, masks, number of layers)."""
    s = min(height, width)
    scenes = {}
    seq = make_layered_sequence(height=height, width=width, num_frames=num_frames, rng=0)
    scenes["4 layers (default)"] = seq
    two = [
        Layer("full", (width / 2, height / 2), (1, 1), velocity=(0.7, -0.4), texture_seed=11),
        Layer(
            "ellipse",
            (0.45 * width, 0.5 * height),
            (0.3 * s, 0.22 * s),
            velocity=(-1.2, 0.6),
            rotation=3.0,
            texture_seed=12,
        ),
    ]
    scenes["2 layers, rotation"] = make_layered_sequence(
        height=height, width=width, num_frames=num_frames, layers=two, rng=1
    )
    three = [
        Layer("full", (width / 2, height / 2), (1, 1), zoom=1.015, texture_seed=21),
        Layer(
            "rectangle",
            (0.3 * width, 0.35 * height),
            (0.18 * s, 0.2 * s),
            velocity=(1.5, 0.8),
            texture_seed=22,
        ),
        Layer(
            "ellipse",
            (0.68 * width, 0.62 * height),
            (0.22 * s, 0.16 * s),
            velocity=(-1.0, -0.5),
            affine=(0.02, -0.015, 0.01, -0.02),
            texture_seed=23,
        ),
    ]
    scenes["3 layers, zoom + affine"] = make_layered_sequence(
        height=height, width=width, num_frames=num_frames, layers=three, rng=2
    )
    weak = make_layered_sequence(
        height=height, width=width, num_frames=num_frames, rng=3, noise=0.0
    )
    gen = np.random.default_rng(3)
    low = 0.5 + 0.25 * (weak.frames - 0.5) + gen.normal(0, 0.01, weak.frames.shape)
    scenes["4 layers, weak texture + noise"] = (
        np.clip(low, 0, 1).astype(np.float32),
        weak.masks,
        len(weak.layers),
    )
    big = [
        Layer("full", (width / 2, height / 2), (1, 1), velocity=(-2.5, 1.0), texture_seed=31),
        Layer(
            "ellipse",
            (0.3 * width, 0.5 * height),
            (0.2 * s, 0.2 * s),
            velocity=(4.0, 0.5),
            texture_seed=32,
        ),
        Layer(
            "rectangle",
            (0.72 * width, 0.45 * height),
            (0.15 * s, 0.22 * s),
            velocity=(-4.5, -1.0),
            rotation=-2.0,
            texture_seed=33,
        ),
    ]
    scenes["3 layers, large motion, crossing"] = make_layered_sequence(
        height=height, width=width, num_frames=num_frames, layers=big, rng=4
    )
    out = {}
    for name, val in scenes.items():
        if isinstance(val, tuple):
            out[name] = val
        else:
            out[name] = (val.frames, val.masks, len(val.layers))
    return out


def davis_sequences(data: Path, max_frames: int | None) -> dict[str, tuple]:
    root = data / "segmentation"
    out = {}
    if not root.is_dir():
        return out
    for seq in sorted(p for p in root.iterdir() if (p / "frames").is_dir()):
        files = sorted((seq / "frames").glob("*.jpg"))
        if max_frames:
            files = files[:max_frames]
        frames = [read_image(f) for f in files]
        masks = np.stack([read_image(seq / "masks" / f"{f.stem}.png") > 0.5 for f in files])
        out[seq.name] = (frames, masks)
    return out


def video_flows(frames, flow_method):
    """Flow between consecutive frames, computed once and shared by the methods."""
    from motion4d.flow import estimate_video_flows

    start = time.perf_counter()
    video = np.stack([f if f.ndim == 3 else np.repeat(f[..., None], 3, 2) for f in frames])
    flows = estimate_video_flows(video.astype(np.float32), method=flow_method)
    return flows, time.perf_counter() - start


def run_method(method, frames, flows, flow_seconds, num_layers):
    """Segment with precomputed flows; seconds per frame include the flow when it is used."""
    name, options = VARIANTS.get(method, (method, {}))
    uses_flow = VIDEO_METHODS[name].meta["needs_flow"]
    res = segment_video(
        frames,
        method=name,
        num_layers=num_layers,
        flows=flows if uses_flow else None,
        **options,
    )
    total = res.seconds + (flow_seconds if uses_flow else 0.0)
    return res, total / len(frames)


def resize_frames(frames, max_side):
    h, w = frames[0].shape[:2]
    return list(resize_images(np.stack(frames), fit_size(h, w, max_side)))


def table(title: str, header: list[str], rows: list[list[str]]) -> None:
    print(f"\n### {title}\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" for _ in header) + "|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=REPO / ".." / "shared" / "data")
    parser.add_argument("--methods", default=",".join([*VIDEO_METHODS, *VARIANTS]))
    parser.add_argument("--flow-method", default=None, help="flow method (registry default)")
    parser.add_argument("--frames", type=int, default=None, help="DAVIS frames per sequence")
    parser.add_argument("--synthetic-frames", type=int, default=6)
    parser.add_argument("--size", default="120x160", help="synthetic HxW")
    parser.add_argument("--max-side", type=int, default=640)
    parser.add_argument("--skip-real", action="store_true")
    parser.add_argument("--skip-synthetic", action="store_true")
    parser.add_argument("--timing", action="store_true", help="time the default on 640x480")
    args = parser.parse_args()
    methods = [m for m in args.methods.split(",") if m]
    for m in methods:
        if m not in VIDEO_METHODS and m not in VARIANTS:
            known = ", ".join([*VIDEO_METHODS, *VARIANTS])
            parser.error(f"unknown method {m!r}; choose from {known}")
    h, w = (int(v) for v in args.size.split("x"))
    flow_name = args.flow_method or "registry default"
    print(f"flow: {flow_name}; date {time.strftime('%Y-%m-%d')}")

    if not args.skip_synthetic:
        suite = synthetic_suite(h, w, args.synthetic_frames)
        names = list(suite)
        rows = []
        sprite_rows = []
        flows = {name: video_flows(suite[name][0], args.flow_method) for name in names}
        for m in methods:
            ious, fs, secs = [], [], []
            for name in names:
                frames, masks, k = suite[name]
                res, spf = run_method(m, frames, *flows[name], k)
                sc = evaluate_masks(masks, res.labels)
                ious.append(sc.mean_iou)
                fs.append(sc.boundary_f)
                secs.append(spf)
                if m == next(iter(VIDEO_METHODS)):
                    model = fit_sprites(frames, np.maximum(res.labels, 0), res.flows, num_iter=4)
                    sprite_rows.append(
                        [name, f"{model.rmse[0]:.4f}", f"{model.rmse[-1]:.4f}", str(model.order)]
                    )
            rows.append(
                [
                    m,
                    *(f"{v:.3f}" for v in ious),
                    f"**{np.mean(ious):.3f}**",
                    f"{np.mean(fs):.3f}",
                    f"{np.mean(secs):.2f}",
                ]
            )
        table(
            f"Synthetic suite ({h}x{w}, {args.synthetic_frames} frames, K given): mean IoU",
            ["method", *names, "mean IoU", "boundary F", "s/frame"],
            rows,
        )
        if sprite_rows:
            table(
                "Layered sprites on the default method's labels: reconstruction RMSE",
                ["scene", "initial", "after EM", "depth order"],
                sprite_rows,
            )

    if not args.skip_real:
        real = davis_sequences(args.data, args.frames)
        if not real:
            print(f"\n(no DAVIS data under {args.data / 'segmentation'}; real sequences skipped)")
        rows = []
        small = {name: resize_frames(fr, args.max_side) for name, (fr, _) in real.items()}
        real_flows = {name: video_flows(small[name], args.flow_method) for name in real}
        for m in methods:
            row = [m]
            js_all, fs_all, secs = [], [], []
            for name, (frames, masks) in real.items():
                res, spf = run_method(m, small[name], *real_flows[name], 2)
                fg = foreground_mask(resize_images(res.labels, masks.shape[1:], nearest=True))
                inner = range(1, len(frames) - 1) if len(frames) > 2 else range(len(frames))
                js = [iou(masks[t], fg[t]) for t in inner]
                fs = [boundary_f_measure(masks[t], fg[t]) for t in inner]
                row += [f"{np.mean(js):.3f}", f"{np.mean(fs):.3f}"]
                js_all.append(np.mean(js))
                fs_all.append(np.mean(fs))
                secs.append(spf)
            row += [f"**{np.mean(js_all):.3f}**", f"{np.mean(fs_all):.3f}", f"{np.mean(secs):.2f}"]
            rows.append(row)
        if real:
            header = ["method"]
            for name in real:
                header += [f"{name} J", f"{name} F"]
            header += ["mean J", "mean F", "s/frame"]
            frames_note = "all frames" if args.frames is None else f"first {args.frames} frames"
            table(
                f"DAVIS 2016 dev sequences ({frames_note}, K = 2, max side {args.max_side})",
                header,
                rows,
            )

    if args.timing:
        # a short clip carries the one-off costs (layer count, merging, imports)
        # over few frames; a longer one shows the cost per frame of a video
        rows = []
        for num_frames in (3, 10):
            seq = make_layered_sequence(height=480, width=640, num_frames=num_frames, rng=5)
            for flow in [args.flow_method, "fast"]:
                row = [str(num_frames), flow or "registry default"]
                for k in (None, 2):
                    res = segment_video(seq.frames, flow_method=flow, num_layers=k)
                    row.append(f"{res.seconds / num_frames:.2f}")
                rows.append(row)
        table(
            "Default method on 640x480 synthetic frames (flow included): s/frame",
            ["frames", "flow", "layers estimated", "2 layers given"],
            rows,
        )


if __name__ == "__main__":
    main()
