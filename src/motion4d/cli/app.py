"""The typer application and the helpers every sub-command shares.

Sub-commands live in sibling modules (one per capability) that register
themselves on `app`; `motion4d.cli.main` imports them all. Commands only parse
arguments, call the public library API and print or write results.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, TypeVar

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

if TYPE_CHECKING:
    from motion4d.io.video import VideoReader

__all__ = [
    "FramesOption",
    "ListMethodsOption",
    "StartOption",
    "UserError",
    "app",
    "check_output_dir",
    "console",
    "describe_range",
    "err_console",
    "fail",
    "main",
    "open_video",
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


def require_output(output: Path | str | None) -> None:
    """Raise `UserError` when the command's ``-o / --output`` was not given."""
    if output is None:
        raise UserError("missing option -o / --output")


def require_video(video: str | None) -> None:
    """Raise `UserError` when the command's video argument was not given."""
    if video is None:
        raise UserError("give a video file, an image folder or a glob pattern")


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


#: ``--start N``: the first frame of a video command's range (0-based).
StartOption = Annotated[
    int, typer.Option("--start", help="First frame to read (0-based); the ones before are skipped.")
]
#: ``--frames N``: how many frames of a video command's range (all when omitted).
FramesOption = Annotated[
    int | None, typer.Option("--frames", help="Read at most this many frames from --start.")
]
#: ``--list-methods``: print a capability's registered methods, default first, and exit.
ListMethodsOption = Annotated[
    bool, typer.Option("--list-methods", help="Print the method names, default first.")
]


def open_video(source: str, start: int = 0, frames: int | None = None) -> VideoReader:
    """A `motion4d.io.VideoReader` over frames [start, start + frames) of `source`.

    The reader seeks instead of decoding the frames before `start` where it can. Raises
    `UserError` when `start` < 0 or `frames` < 1.
    """
    from motion4d.io import VideoReader

    if start < 0:
        raise UserError(f"--start must be >= 0; got {start}")
    if frames is not None and frames < 1:
        raise UserError(f"--frames must be >= 1; got {frames}")
    return VideoReader(source, start=start, frames=frames)


def describe_range(source: str, start: int, frames: int | None) -> str:
    """``'clip.mp4'`` or ``'clip.mp4' (frames 60-89)`` for messages about a frame range."""
    if start == 0 and frames is None:
        return repr(source)
    end = "end" if frames is None else str(start + frames - 1)
    return f"{source!r} (frames {start}-{end})"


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


_PACKAGE_DIR = Path(__file__).resolve().parent.parent


def is_user_error(err: BaseException) -> bool:
    """Whether `err` reports a problem with the user's input rather than a bug of ours.

    The library's convention is that public functions validate their inputs and raise
    ``ValueError`` / ``TypeError`` with a message naming the problem. So a ``ValueError`` or
    ``TypeError`` counts as a user error when motion4d itself raised it (the innermost frame of
    its traceback lies in the motion4d package); the same exception raised deep inside numpy,
    OpenCV or torch means our code let bad data through or has a bug. Missing files and
    permission problems are always user errors.
    """
    if isinstance(err, UserError | FileNotFoundError | IsADirectoryError | PermissionError):
        return True
    if not isinstance(err, ValueError | TypeError):
        return False
    tb = err.__traceback__
    if tb is None:
        return True
    while tb.tb_next is not None:
        tb = tb.tb_next
    try:
        Path(tb.tb_frame.f_code.co_filename).resolve().relative_to(_PACKAGE_DIR)
    except ValueError:
        return False
    return True


def _report_bug(err: BaseException) -> None:
    """Print a short traceback (the innermost frames) for an unexpected exception."""
    import traceback

    frames = traceback.extract_tb(err.__traceback__)[-4:]
    err_console.print(
        "[red]internal error[/red] (a bug in motion4d, please report it):", highlight=False
    )
    for line in traceback.format_list(frames):
        err_console.print(line.rstrip(), highlight=False, markup=False, soft_wrap=True)
    err_console.print(f"{type(err).__name__}: {err}", highlight=False, markup=False)


def run(argv: list[str] | None = None) -> int:
    """Run the CLI.

    Returns
    -------
    int
        0 on success; 2 for a user error (bad input, bad option), reported as one line on
        stderr; 1 for a bug of ours, reported with a short traceback; 130 on Ctrl-C.
    """
    try:
        app(args=argv, standalone_mode=False)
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
        if is_user_error(err):
            msg = str(err).splitlines()[0] if str(err) else type(err).__name__
            err_console.print(f"[red]error:[/red] {msg}", highlight=False, soft_wrap=True)
            return 2
        _report_bug(err)
        return 1
    return 0


def main() -> None:
    """Console-script entry point (``motion4d``): exits with `run`'s code."""
    import sys

    sys.exit(run())
