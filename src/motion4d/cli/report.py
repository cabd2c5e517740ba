"""Sub-commands ``report`` (an HTML page of a run) and ``view`` (a local 3D viewer)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from motion4d.cli.app import UserError, app, console, err_console


@app.command("report")
def report_command(
    run_dir: Annotated[Path | None, typer.Argument(help="A folder of motion4d outputs.")] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="The report .html file.")
    ] = None,
) -> None:
    """Write one self-contained HTML page showing a run's flow, tracks, segments, models."""
    from motion4d.report import build_report

    if run_dir is None or output is None:
        raise UserError("give a RUN_DIR and -o report.html")
    path = build_report(run_dir, output)
    console.print(f"report: {path}", highlight=False)


@app.command("view")
def view_command(
    model: Annotated[Path | None, typer.Argument(help="fit4d output folder or PLY file.")] = None,
    port: Annotated[int, typer.Option("--port", help="Port on localhost (0: any free).")] = 8080,
    timeout: Annotated[
        float | None, typer.Option("--timeout", help="Stop after this many seconds.")
    ] = None,
) -> None:
    """Open an interactive 3D viewer of a 4D model (time slider) or a point cloud."""
    from motion4d.report import launch_viewer

    if model is None:
        raise UserError("give a fit4d output folder or a PLY file")
    if not 0 <= port < 65536:
        raise UserError(f"--port must be in [0, 65535]; got {port}")
    try:
        import viser  # noqa: F401
    except ImportError:
        raise UserError("the viewer needs viser: pip install 'motion4d[report]'") from None
    try:
        launch_viewer(
            model,
            port=port,
            timeout=timeout,
            on_ready=lambda url: err_console.print(f"viewer at {url} (Ctrl-C stops)"),
        )
    except KeyboardInterrupt:
        pass
