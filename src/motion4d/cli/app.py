"""The typer application and the helpers every sub-command shares.

Sub-commands live in sibling modules (one per capability) that register
themselves on `app`; `motion4d.cli.main` imports them all. Commands only parse
arguments, call the public library API and print or write results.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import TypeVar

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

__all__ = [
    "UserError",
    "app",
    "check_output_dir",
    "console",
    "err_console",
    "fail",
    "print_methods",
    "progress_iter",
]

app = typer.Typer(
    name="motion4d",
    help="Recover, segment and model motion in video.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()
err_console = Console(stderr=True)

T = TypeVar("T")


class UserError(ValueError):
    """A problem with the user's input, reported as one line with exit code 2."""


def fail(message: str) -> None:
    """Raise `UserError` with `message`."""
    raise UserError(message)


def check_output_dir(path: Path) -> Path:
    """Check that `path` can become an output directory (it or its parent exists).

    Raises `UserError` when `path` is an existing file or its parent is missing; the
    caller creates the directory when it is about to write into it.
    """
    if path.exists() and not path.is_dir():
        raise UserError(f"output {str(path)!r} exists and is not a directory")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UserError(f"output directory's parent does not exist: {str(parent)!r}")
    return path


def print_methods(registry: Mapping[str, object]) -> None:
    """Print a registry's methods for ``--list-methods``: ``name  summary``, default first.

    Every command lists methods through this one function, so the listing looks the same
    everywhere.
    """
    from motion4d._registry import Registry

    if isinstance(registry, Registry):
        rows = registry.summaries()
    else:
        rows = [(name, getattr(m, "summary", "")) for name, m in registry.items()]
    width = max((len(n) for n, _ in rows), default=0)
    for name, summary in rows:
        typer.echo(f"{name:<{width}}  {summary}".rstrip())


def progress_iter(
    items: Iterable[T],
    *,
    description: str,
    total: int | None = None,
    status: Callable[[], str] | None = None,
) -> Iterator[T]:
    """Yield `items` while showing a rich progress bar on a terminal (quiet otherwise).

    `status`, when given, is called after each item; its text is shown after the bar
    (for example the current loss and PSNR of a fit).
    """
    columns = [
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    ]
    if status is not None:
        columns.append(TextColumn("{task.fields[status]}"))
    progress = Progress(
        *columns, console=err_console, disable=not err_console.is_terminal, transient=False
    )
    with progress:
        task = progress.add_task(description, total=total, status="")
        for item in items:
            yield item
            if status is not None:
                progress.update(task, advance=1, status=status())
            else:
                progress.advance(task)


def run(argv: list[str] | None = None) -> int:
    """Run the CLI; user errors become one line on stderr and exit code 2."""
    try:
        app(args=argv, standalone_mode=False)
    except (ValueError, TypeError, FileNotFoundError, IsADirectoryError, PermissionError) as err:
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        err_console.print(f"[red]error:[/red] {msg}", highlight=False, soft_wrap=True)
        return 2
    except KeyboardInterrupt:
        err_console.print("interrupted")
        return 130
    except SystemExit as exc:  # typer.Exit inside commands
        return int(exc.code or 0)
    except Exception as err:
        # typer's (vendored click) usage errors know how to show themselves
        if hasattr(err, "show") and isinstance(getattr(err, "exit_code", None), int):
            err.show()
            return int(err.exit_code)
        if type(err).__name__ == "Abort":
            return 1
        raise
    return 0
