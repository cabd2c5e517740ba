"""`build_report`: one self-contained HTML page for whatever a run folder holds.

Plots are plotly figures: the 4D and SfM views must be interactive (rotate, zoom, a time
slider) and plotly draws those with the same library as the static charts, its JavaScript
inlined once so that the page opens with no network. Images and videos are inlined as data
URIs (PNG, VP8 WebM).
"""

from __future__ import annotations

import datetime as _dt
import html
import os
from pathlib import Path

from motion4d.io.atomic import atomic_path
from motion4d.report.sections import SECTIONS

__all__ = ["SECTIONS", "build_report"]

_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
figure { display: inline-block; margin: 0.5em; vertical-align: top; }
figcaption { font-size: 0.85em; color: #555; }
video, img { max-width: 520px; border: 1px solid #ddd; } img.legend { width: 160px; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
td, th { border: 1px solid #ccc; padding: 2px 8px; text-align: right; }
nav a { margin-right: 1em; }
"""


def build_report(
    run_dir: str | os.PathLike[str],
    output: str | os.PathLike[str],
    *,
    sections: list[str] | None = None,
) -> Path:
    """Write an HTML report of a run folder (any command's outputs, found by their files).

    Parameters
    ----------
    run_dir : path-like
        A folder written by motion4d commands (flow, track, segment, fit4d, sfm, batch,
        demo, benchmarks' markdown tables).
    output : path-like
        The ``.html`` file, written atomically.
    sections : list of str, optional
        Keys of `SECTIONS` to include (default all).

    Returns
    -------
    Path
        `output`.

    Raises
    ------
    ValueError
        If `run_dir` is not a folder, a section is unknown, or nothing in it can be shown.
    """
    import plotly.offline

    root = Path(run_dir)
    if not root.is_dir():
        raise ValueError(f"run folder does not exist or is not a folder: {str(root)!r}")
    names = SECTIONS.names() if sections is None else [SECTIONS.resolve(s) for s in sections]
    body, nav = [], []
    for name in names:
        parts = SECTIONS.get(name).function(root)
        if parts:
            title = SECTIONS.get(name).summary.split(":")[0]
            nav.append(f'<a href="#{name}">{html.escape(title)}</a>')
            body.append(
                f'<section id="{name}"><h2>{html.escape(title)}</h2>{"".join(parts)}</section>'
            )
    if not body:
        raise ValueError(
            f"nothing to report in {str(root)!r}: no flow, tracks, segments, 4D "
            "model, SfM model or tables found"
        )
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    page = (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>motion4d report: {html.escape(root.resolve().name)}</title><style>{_CSS}</style>"
        f"<script>{plotly.offline.get_plotlyjs()}</script></head><body>"
        f"<h1>motion4d report: {html.escape(str(root.resolve()))}</h1><p>written {stamp}</p>"
        f"<nav>{''.join(nav)}</nav>{''.join(body)}</body></html>"
    )
    out = Path(output)
    with atomic_path(out, "report") as tmp:
        tmp.write_text(page, encoding="utf-8")
    return out
