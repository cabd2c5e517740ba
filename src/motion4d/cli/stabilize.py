"""Sub-commands ``stabilize`` and ``eval-stabilization``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from motion4d.cli.app import UserError, app, print_methods, progress_iter, require_output


@app.command("stabilize")
def stabilize_command(
    video: Annotated[
        str | None, typer.Argument(help="Video file, image folder or glob pattern.")
    ] = None,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Output .mp4.")] = None,
    method: Annotated[
        str, typer.Option("--method", "-m", help="Motion model: affine, similarity, homography.")
    ] = "affine",
    smoothing: Annotated[
        str, typer.Option("--smoothing", help="gaussian (default) or l1.")
    ] = "gaussian",
    crop_ratio: Annotated[
        float, typer.Option("--crop-ratio", help="Crop window side over the frame side.")
    ] = 0.8,
    border: Annotated[str, typer.Option("--border", help="fill or crop.")] = "fill",
    sigma: Annotated[float, typer.Option("--sigma", help="Gaussian smoothing, frames.")] = 15.0,
    window: Annotated[int, typer.Option("--window", help="Frames per L1 window.")] = 60,
    list_methods: Annotated[
        bool, typer.Option("--list-methods", help="Print motion models and smoothers.")
    ] = False,
) -> None:
    """Stabilize a shaky video (KLT camera path, Gaussian or L1-optimal smoothing)."""
    from motion4d.apps import MOTION_MODELS, SMOOTHING, StabilizeParams, stabilize_video
    from motion4d.io import VideoReader, check_output_path

    if list_methods:
        print_methods(MOTION_MODELS)
        print_methods(SMOOTHING)
        return
    if video is None:
        raise UserError("give a video file, image folder or glob pattern")
    require_output(output)
    check_output_path(output, "output")
    if output.suffix.lower() != ".mp4":
        raise UserError(f"output must be an .mp4 path; got {str(output)!r}")
    params = StabilizeParams(
        model=method,
        smoothing=smoothing,
        crop_ratio=crop_ratio,
        border=border,
        sigma=sigma,
        window=window,
    )
    total = VideoReader(video).frame_count

    def progress(frames):
        return progress_iter(frames, description=f"stabilize ({smoothing})", total=total)

    count = stabilize_video(video, output, params, progress=progress)
    typer.echo(f"wrote {count} stabilized frames to {output}")


@app.command("eval-stabilization")
def eval_stabilization_command(
    original: Annotated[str, typer.Argument(help="The original video.")],
    stabilized: Annotated[str, typer.Argument(help="The stabilized video.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
    stride: Annotated[
        int, typer.Option("--stride", help="Cropping / distortion on every N-th frame.")
    ] = 1,
) -> None:
    """Cropping ratio (scale and area), distortion, stability and ITF (Liu et al. 2013)."""
    from motion4d.apps import evaluate_stabilization

    m = evaluate_stabilization(original, stabilized, stride=stride)
    if as_json:
        typer.echo(json.dumps(m.as_dict(), indent=2))
        return
    for key, value in m.as_dict().items():
        typer.echo(f"{key:<24} {value:.4f}" if isinstance(value, float) else f"{key:<24} {value}")
