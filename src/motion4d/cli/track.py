"""Sub-command ``track``: point trajectories through a video."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from motion4d.cli.app import (
    FramesOption,
    ListMethodsOption,
    StartOption,
    UserError,
    app,
    describe_range,
    open_video,
    print_methods,
    progress_iter,
    require_output,
)


def _tracker_options(
    method: str, max_features: int | None, spacing: int | None, flow_method: str | None
) -> dict:
    opts: dict = {}
    if max_features is not None:
        if method == "particles":
            raise UserError("--max-features does not apply to --method particles (use --spacing)")
        if max_features < 1:
            raise UserError(f"--max-features must be >= 1; got {max_features}")
        opts["max_features"] = max_features
    if spacing is not None:
        if method != "particles":
            raise UserError("--spacing applies to --method particles only")
        if spacing < 1:
            raise UserError(f"--spacing must be >= 1; got {spacing}")
        opts["spacing"] = spacing
    if flow_method is not None:
        if method != "particles":
            raise UserError("--flow-method applies to --method particles only")
        from motion4d.flow import METHODS as FLOW_METHODS

        opts["flow_method"] = FLOW_METHODS.resolve(flow_method)
    return opts


@app.command("track")
def track_command(
    video: Annotated[
        str | None, typer.Argument(help="Video file, image folder or glob pattern.")
    ] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Output tracks .npz.")
    ] = None,
    method: Annotated[
        str, typer.Option("--method", "-m", help="klt, particles, sift, orb or mser.")
    ] = "klt",
    overlay: Annotated[
        Path | None, typer.Option("--overlay", help="Also write the video with tracks (.mp4).")
    ] = None,
    max_features: Annotated[
        int | None, typer.Option("--max-features", help="Most features (klt, sift, orb, mser).")
    ] = None,
    spacing: Annotated[
        int | None, typer.Option("--spacing", help="Particle spacing in pixels (particles).")
    ] = None,
    flow_method: Annotated[
        str | None, typer.Option("--flow-method", help="Dense flow method (particles).")
    ] = None,
    start: StartOption = 0,
    frames: FramesOption = None,
    list_methods: ListMethodsOption = False,
) -> None:
    """Track points through a video and save them as (F, N, 2) points plus (F, N) visibility.

    ``--start`` and ``--frames`` choose the range of frames to read (frame 0 of the tracks
    is frame ``--start`` of the video).
    """
    from motion4d.io import check_output_path
    from motion4d.track import METHODS, save_tracks, write_overlay

    if list_methods:
        print_methods(METHODS)
        return
    if video is None:
        raise UserError("give a video file, image folder or glob pattern")
    require_output(output)
    method = METHODS.resolve(method)
    check_output_path(output, "output")
    if output.suffix.lower() != ".npz":
        raise UserError(f"output must be an .npz path; got {str(output)!r}")
    if overlay is not None:
        check_output_path(overlay, "overlay")
        if overlay.suffix.lower() != ".mp4":
            raise UserError(f"overlay must be an .mp4 path; got {str(overlay)!r}")
    opts = _tracker_options(method, max_features, spacing, flow_method)
    reader = open_video(video, start, frames)
    total = reader.frame_count
    tracker = METHODS[method].function(**opts)
    count = 0
    for frame in progress_iter(reader, description=f"track ({method})", total=total):
        tracker.update(frame)
        count += 1
    if count < 2:
        raise UserError(
            f"{describe_range(video, start, frames)} has {count} frame(s); "
            "tracking needs at least 2"
        )
    tracks = tracker.tracks()
    if overlay is not None:
        write_overlay(overlay, open_video(video, start, frames), tracks, fps=reader.fps)
    save_tracks(output, tracks)
    typer.echo(
        f"wrote {tracks.num_points} tracks over {tracks.num_frames} frames to {output}"
        + (f" and {overlay}" if overlay is not None else "")
    )
