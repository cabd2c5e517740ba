"""Sub-commands ``compress`` and ``decompress``: the motion-compensated video codec."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from motion4d.cli.app import (
    UserError,
    app,
    print_methods,
    progress_iter,
    require_output,
    require_video,
)


@app.command("compress")
def compress_command(
    video: Annotated[
        str | None, typer.Argument(help="Video file, image folder or glob pattern.")
    ] = None,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Output file.")] = None,
    mode: Annotated[
        str, typer.Option("--mode", help="Prediction: blocks, sprites, difference or none.")
    ] = "blocks",
    quant_step: Annotated[
        float, typer.Option("--quant-step", "-q", help="DCT quantizer step (intensity units).")
    ] = 8.0,
    gop: Annotated[
        int | None,
        typer.Option("--gop", help="Intra period (blocks) or sprite group length (sprites)."),
    ] = None,
    search_radius: Annotated[
        int, typer.Option("--search-radius", help="Block-matching search range, pixels.")
    ] = 7,
    flow_method: Annotated[
        str | None, typer.Option("--flow-method", help="Flow behind the sprite layers.")
    ] = None,
    list_methods: Annotated[
        bool, typer.Option("--list-methods", help="Print the prediction modes, default first.")
    ] = False,
) -> None:
    """Compress a video with motion-compensated prediction and DCT-coded residuals."""
    from motion4d.apps.compress import PREDICTIONS, compress_video
    from motion4d.io import VideoReader

    if list_methods:
        print_methods(PREDICTIONS)
        return
    PREDICTIONS.get(mode)
    require_video(video)
    require_output(output)
    reader = VideoReader(video)
    result = compress_video(
        reader,
        output,
        mode=mode,
        quant_step=quant_step,
        gop=gop,
        fps=reader.fps,
        search_radius=search_radius,
        flow_method=flow_method,
        progress=lambda it: progress_iter(it, description="encode", total=reader.frame_count),
    )
    typer.echo(
        f"wrote {output}: {result.num_frames} frames, {result.bytes} bytes "
        f"({result.bits_per_pixel:.3f} bit/pixel), PSNR {result.psnr:.2f} dB, residual energy "
        f"{result.residual_energy:.1f}, mode {mode}"
    )


@app.command("decompress")
def decompress_command(
    compressed: Annotated[Path, typer.Argument(help="File written by motion4d compress.")],
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Output .mp4 (lossless-ish x264).")
    ] = None,
) -> None:
    """Decode a compressed video back to frames (written as a high-quality mp4)."""
    from motion4d.apps.compress import decompress_video, read_codec_header
    from motion4d.io import VideoWriter

    require_output(output)
    if not compressed.is_file():
        raise UserError(f"no such file: {str(compressed)!r}")
    header = read_codec_header(compressed)
    count = 0
    with VideoWriter(output, fps=float(header["fps"]), crf=0) as writer:
        for frame in progress_iter(decompress_video(compressed), description="decode"):
            writer.write(frame)
            count += 1
    typer.echo(f"wrote {count} frames to {output}")
