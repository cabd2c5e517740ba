"""Sub-command ``describe``: MPEG-7-style motion description of a video's segments."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated

import typer

from motion4d.cli.app import UserError, app, progress_iter, require_output

_UNLABELLED_PNG = 255


def _label_maps(run_dir: Path):
    """Label maps of a ``motion4d segment`` run directory, one at a time (255 -> -1)."""
    import numpy as np

    from motion4d.io import read_image

    files = sorted(p for p in run_dir.iterdir() if re.fullmatch(r"labels_\d+\.png", p.name))
    if not files:
        raise UserError(f"{str(run_dir)!r} holds no labels_NNNNN.png (a motion4d segment run)")

    def maps():
        for f in files:
            lab = np.asarray(np.round(read_image(f, gray=True) * 255.0), np.int32)
            yield np.where(lab == _UNLABELLED_PNG, -1, lab)

    return maps()


@app.command("describe")
def describe_command(
    source: Annotated[
        str | None,
        typer.Argument(help="Video (segmented here), or the output folder of motion4d segment."),
    ] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="desc.json or desc.xml.")
    ] = None,
    video: Annotated[
        str | None, typer.Option("--video", help="The segmented video (with a RUN_DIR source).")
    ] = None,
    method: Annotated[
        str | None, typer.Option("--method", "-m", help="Segmentation method name.")
    ] = None,
    layers: Annotated[
        int | None, typer.Option("--layers", "-k", help="Layers per window, background included.")
    ] = None,
    flow_method: Annotated[
        str | None, typer.Option("--flow-method", help="Optical flow method name.")
    ] = None,
    window: Annotated[int, typer.Option("--window", help="Frames per window.")] = 16,
) -> None:
    """Describe every moving segment: parametric motion, trajectory and activity (MPEG-7)."""
    from motion4d.apps.metadata import describe_segments
    from motion4d.apps.metadata_io import write_description
    from motion4d.io import VideoReader

    if source is None:
        raise UserError("give a video, or a motion4d segment output folder with --video")
    require_output(output)
    if Path(output).suffix.lower() not in (".json", ".xml"):
        raise UserError(f"output must end in .json or .xml; got {str(output)!r}")
    labels = None
    if Path(source).is_dir() and any(Path(source).glob("labels_*.png")):
        if video is None:
            raise UserError("a segment run folder needs --video VIDEO (the video it segmented)")
        labels = _label_maps(Path(source))
        reader = VideoReader(video)
    else:
        reader = VideoReader(source)
    desc = describe_segments(
        reader,
        labels=labels,
        fps=reader.fps,
        window=window,
        method=method,
        num_layers=layers,
        flow_method=flow_method,
        progress=lambda it: progress_iter(it, description="describe", total=reader.frame_count),
    )
    write_description(desc, output)
    typer.echo(f"wrote {output}: {len(desc.segments)} segments over {desc.num_frames} frames")
