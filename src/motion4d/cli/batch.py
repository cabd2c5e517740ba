"""Sub-command ``batch``: one command over many inputs on Dask distributed."""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import Annotated

import typer

from motion4d.cli.app import UserError, app, console, err_console, print_methods, progress_iter


@app.command("batch")
def batch_command(
    pipeline: Annotated[
        str | None, typer.Argument(help="Command to run on every input (see --list-methods).")
    ] = None,
    inputs: Annotated[list[str] | None, typer.Argument(help="Inputs, one item each.")] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Output directory, a folder per input.")
    ] = None,
    scheduler: Annotated[
        str,
        typer.Option(
            "--scheduler", help="'local' (a LocalCluster), 'serial', or a scheduler address."
        ),
    ] = "local",
    workers: Annotated[int, typer.Option("--workers", help="Local cluster processes.")] = 2,
    args: Annotated[
        str,
        typer.Option(
            "--args",
            help="Extra arguments of every command; {stem} and {input} are substituted.",
        ),
    ] = "",
    list_methods: Annotated[
        bool, typer.Option("--list-methods", help="Print the pipelines, default first.")
    ] = False,
) -> None:
    """Run a command over many inputs: resumable, one failure does not stop the rest."""
    from motion4d.batch import PIPELINES, run_batch

    if list_methods:
        print_methods(PIPELINES)
        return
    if pipeline is None or not inputs:
        raise UserError("give a PIPELINE and at least one input")
    if output is None:
        raise UserError("give the output directory with -o")
    try:
        extra = shlex.split(args)
    except ValueError as err:
        raise UserError(f"--args cannot be parsed: {err}") from None

    def bar(items, total):
        return progress_iter(items, description=f"batch {pipeline}", total=total)

    items, summary = run_batch(
        pipeline,
        inputs,
        output,
        scheduler=scheduler,
        workers=workers,
        extra_args=extra,
        on_start=lambda line: err_console.print(line, highlight=False),
        progress=bar,
    )
    counts = {s: sum(i.status == s for i in items) for s in ("done", "skipped", "failed")}
    for item in items:
        if item.status == "failed":
            err_console.print(f"failed: {item.input}: {item.error}", highlight=False, markup=False)
    console.print(
        f"{counts['done']} done, {counts['skipped']} skipped, {counts['failed']} failed; "
        f"summary: {summary}",
        highlight=False,
    )
    if counts["failed"]:
        # 2 when every failure was a user error of that item (bad input), 1 if one was a bug
        bugs = any(i.status == "failed" and not i.error.startswith("exit 2:") for i in items)
        raise typer.Exit(1 if bugs else 2)
