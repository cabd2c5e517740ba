"""Command-line interface: ``motion4d <command> ...``.

Each capability registers its sub-command in its own module; importing them
here puts them on the shared typer `app`.
"""

from motion4d.cli import batch as _batch  # noqa: F401  (registers commands)
from motion4d.cli import compress as _compress  # noqa: F401
from motion4d.cli import demo as _demo  # noqa: F401
from motion4d.cli import describe as _describe  # noqa: F401
from motion4d.cli import flow as _flow  # noqa: F401
from motion4d.cli import fourd as _fourd  # noqa: F401
from motion4d.cli import geometry as _geometry  # noqa: F401
from motion4d.cli import remove as _remove  # noqa: F401
from motion4d.cli import report as _report  # noqa: F401
from motion4d.cli import retrieval as _retrieval  # noqa: F401
from motion4d.cli import segment as _segment  # noqa: F401
from motion4d.cli import segment_tracks as _segment_tracks  # noqa: F401
from motion4d.cli import sfm as _sfm  # noqa: F401
from motion4d.cli import stabilize as _stabilize  # noqa: F401
from motion4d.cli import stereo as _stereo  # noqa: F401
from motion4d.cli import track as _track  # noqa: F401
from motion4d.cli.app import app, main, run

__all__ = ["app", "main", "run"]
