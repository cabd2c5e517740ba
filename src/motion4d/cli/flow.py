"""Sub-commands: ``flow`` (two frames or a whole video) and ``eval-flow``."""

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
    check_output_dir,
    describe_range,
    open_video,
    print_methods,
    progress_iter,
    require_output,
)


def _method_or_fail(method: str | None) -> str:
    from motion4d.flow import METHODS

    return METHODS.resolve(method)


def _flow_pair(image0: Path, image1: Path, output: Path, method: str, viz: Path | None) -> None:
    from motion4d.flow import estimate_flow, flow_to_color
    from motion4d.io import check_output_path, read_image, write_flow, write_image

    check_output_path(output, "output")
    if viz is not None:
        check_output_path(viz, "viz")
    a = read_image(image0)
    b = read_image(image1)
    if a.shape[:2] != b.shape[:2]:
        raise UserError(
            f"frames differ in size: {str(image0)!r} is {a.shape[1]}x{a.shape[0]}, "
            f"{str(image1)!r} is {b.shape[1]}x{b.shape[0]}"
        )
    flow = estimate_flow(a, b, method=method)
    write_flow(output, flow)
    if viz is not None:
        write_image(viz, flow_to_color(flow))
    typer.echo(f"wrote {output}" + (f" and {viz}" if viz else ""))


def _flow_video(
    source: str, output: Path, method: str, start: int = 0, frames: int | None = None
) -> None:
    from motion4d.flow import estimate_flow, flow_to_color
    from motion4d.io import VideoWriter, write_flow

    reader = open_video(source, start, frames)
    name = describe_range(source, start, frames)
    total = reader.frame_count
    if total is not None and total < 2:
        raise UserError(f"{name} has {total} frame(s); flow needs at least 2")
    out_dir = check_output_dir(output)
    out_dir.mkdir(exist_ok=True)
    pairs = 0
    with VideoWriter(out_dir / "flow.mp4", fps=reader.fps) as writer:
        prev = None
        frames = progress_iter(reader, description="flow", total=None if total is None else total)
        for frame in frames:
            if prev is not None:
                flow = estimate_flow(prev, frame, method=method)
                write_flow(out_dir / f"flow_{pairs:05d}.flo", flow)
                writer.write(flow_to_color(flow))
                pairs += 1
            prev = frame
        if pairs == 0:
            raise UserError(
                f"{name} has {0 if prev is None else 1} frame(s); flow needs at least 2"
            )
    typer.echo(f"wrote {pairs} flow fields and flow.mp4 to {out_dir}")


@app.command("flow")
def flow_command(
    inputs: Annotated[
        list[str] | None,
        typer.Argument(help="Two images (IMG0 IMG1), or one video / image folder / glob."),
    ] = None,
    output: Annotated[
        Path | None,
        typer.Option("-o", "--output", help="Output .flo/.png (two images) or directory (video)."),
    ] = None,
    method: Annotated[str | None, typer.Option("--method", "-m", help="Flow method name.")] = None,
    viz: Annotated[
        Path | None, typer.Option("--viz", help="Colour-coded flow PNG (two-image mode).")
    ] = None,
    start: StartOption = 0,
    frames: FramesOption = None,
    list_methods: ListMethodsOption = False,
) -> None:
    """Estimate dense optical flow between two images or along a video.

    With a video, ``--start`` and ``--frames`` choose the range of frames to read.
    """
    from motion4d.flow import METHODS

    if list_methods:
        print_methods(METHODS)
        return
    name = _method_or_fail(method)
    if not inputs:
        raise UserError("give two images, or one video, image folder or glob pattern")
    require_output(output)
    if len(inputs) == 2:
        if start or frames is not None:
            raise UserError("--start / --frames are for video mode (one VIDEO input)")
        a, b = (Path(p) for p in inputs)
        for p in (a, b):
            if not p.exists():
                raise FileNotFoundError(f"no such file: {str(p)!r}")
        _flow_pair(a, b, output, name, viz)
    elif len(inputs) == 1:
        if viz is not None:
            raise UserError("--viz is for two-image mode; video mode writes flow.mp4")
        from motion4d.io.image import IMAGE_EXTENSIONS

        if Path(inputs[0]).suffix.lower() in IMAGE_EXTENSIONS and Path(inputs[0]).is_file():
            raise UserError(f"{inputs[0]!r} is a single image; give two images or a video")
        _flow_video(inputs[0], output, name, start, frames)
    else:
        raise UserError(f"give two images or one video; got {len(inputs)} inputs")


@app.command("eval-flow")
def eval_flow_command(
    prediction: Annotated[Path, typer.Argument(help="Estimated flow (.flo or KITTI .png).")],
    truth: Annotated[Path, typer.Argument(help="Ground-truth flow (.flo or KITTI .png).")],
    json_output: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Print endpoint error (EPE), angular error (AAE) and the KITTI Fl outlier rate."""
    from motion4d.flow import evaluate_flow
    from motion4d.io import read_flow

    pred = read_flow(prediction)
    gt = read_flow(truth)
    if pred.shape != gt.shape:
        raise UserError(
            f"prediction is {pred.shape[1]}x{pred.shape[0]} but ground truth is "
            f"{gt.shape[1]}x{gt.shape[0]}"
        )
    err = evaluate_flow(pred, gt)
    if json_output:
        import json

        typer.echo(json.dumps(err._asdict()))
    else:
        typer.echo(
            f"EPE {err.epe:.4f} px  AAE {err.aae:.4f} deg  Fl {100 * err.fl:.2f} %  "
            f"({err.num_valid} pixels)"
        )


@app.command("version")
def version_command() -> None:
    """Print the motion4d version."""
    from motion4d import __version__

    typer.echo(__version__)
