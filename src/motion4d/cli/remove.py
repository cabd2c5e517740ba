"""Sub-command ``remove``: delete a moving object from a video."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from motion4d.cli.app import UserError, app, progress_iter, require_output


@app.command("remove")
def remove_command(
    video: Annotated[str, typer.Argument(help="Video file, image folder or glob pattern.")],
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Output .mp4.")] = None,
    masks: Annotated[
        str | None, typer.Option("--mask", help="Folder or glob of masks (white = object).")
    ] = None,
    layer: Annotated[
        int | None, typer.Option("--layer", help="Remove motion layer K (>= 1) of segment.")
    ] = None,
    radius: Annotated[
        int, typer.Option("--radius", help="Frames searched on each side for background.")
    ] = 12,
    inpaint: Annotated[
        str, typer.Option("--inpaint", help="Fallback for unseen pixels: telea or ns.")
    ] = "telea",
) -> None:
    """Remove an object: background mosaic from aligned frames, then inpainting."""
    from motion4d.apps import remove_object
    from motion4d.io import VideoReader, check_output_path

    require_output(output)
    check_output_path(output, "output")
    if output.suffix.lower() != ".mp4":
        raise UserError(f"output must be an .mp4 path; got {str(output)!r}")
    if (masks is None) == (layer is None):
        raise UserError("give exactly one of --mask MASKS or --layer K")
    total = VideoReader(video).frame_count

    def progress(frames):
        return progress_iter(frames, description="remove", total=total)

    count = remove_object(
        video,
        output,
        masks=masks,
        layer=layer,
        radius=radius,
        inpaint=inpaint,
        progress=progress,
    )
    typer.echo(f"wrote {count} frames to {output}")
