"""The parts of a report: each finds its artifacts in a run folder and draws them.

A section is registered in `SECTIONS` with a function ``build(run_dir) -> list[str]`` that
returns HTML fragments (empty when the folder holds nothing of its kind). Plots are plotly
figures without their JavaScript (the page inlines plotly.js once); images and videos are
data URIs (`motion4d.report.media`), so the page is one self-contained file.
"""

from __future__ import annotations

import html
import json
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from motion4d._registry import Registry
from motion4d.report.media import png_data_uri, webm_data_uri

__all__ = ["MAX_FRAMES", "SECTIONS", "figure_html"]

MAX_FRAMES = 150
"""Most frames drawn in one report video (longer runs are subsampled evenly)."""

SECTIONS: Registry[Callable[[Path], list[str]]] = Registry("report section")


def figure_html(fig) -> str:
    """A plotly figure as a ``<div>`` (plotly.js itself is inlined once by the page)."""
    return fig.to_html(full_html=False, include_plotlyjs=False, config={"responsive": True})


def _video(uri: str, caption: str) -> str:
    return (
        f'<figure><video controls loop muted autoplay playsinline src="{uri}"></video>'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


def _image(uri: str, caption: str, css: str = "") -> str:
    return (
        f'<figure><img class="{css}" src="{uri}" alt="{html.escape(caption)}">'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


def _subsample(items: list, limit: int = MAX_FRAMES) -> list:
    if len(items) <= limit:
        return items
    return [items[i] for i in np.linspace(0, len(items) - 1, limit).round().astype(int)]


def _relative(path: Path, root: Path) -> str:
    rel = path.relative_to(root).as_posix()
    return rel if rel != "." else root.name


def _mp4_frames(path: Path) -> list[np.ndarray]:
    """At most `MAX_FRAMES` frames of a video, evenly spaced, decoded as a stream."""
    from motion4d.io import VideoReader

    reader = VideoReader(path)
    count = reader.frame_count
    if count is None:  # the container does not say: keep every frame, then subsample
        return _subsample(list(reader))
    keep = set(_subsample(list(range(count))))
    return [frame for t, frame in enumerate(reader) if t in keep]


def _flow_dirs(run_dir: Path) -> list[Path]:
    dirs = sorted({p.parent for p in run_dir.rglob("*.flo")})
    return [d for d in dirs if d.name != "ground_truth"]


@SECTIONS.register("flow", summary="optical flow: colour-wheel video, magnitudes, EPE maps")
def flow_section(run_dir: Path) -> list[str]:
    """Colour-coded flow video with the wheel legend, magnitude histogram, EPE maps."""
    import plotly.graph_objects as go

    from motion4d.flow import evaluate_flow, flow_to_color
    from motion4d.io import read_flo

    parts = []
    for folder in _flow_dirs(run_dir):
        files = _subsample(sorted(folder.glob("*.flo")))
        flows = [read_flo(f) for f in files]
        mags = np.concatenate([np.hypot(f[..., 0], f[..., 1]).ravel() for f in flows])
        mags = mags[np.isfinite(mags)]
        top = float(np.percentile(mags, 99)) if mags.size else 1.0
        top = max(top, 1e-3)
        title = f"Optical flow: {_relative(folder, run_dir)} ({len(files)} fields)"
        parts.append(f"<h3>{html.escape(title)}</h3>")
        frames = [flow_to_color(f, max_flow=top) for f in flows]
        parts.append(_video(webm_data_uri(frames, fps=5), f"flow, full saturation at {top:.2f} px"))
        yy, xx = np.mgrid[-1:1:129j, -1:1:129j]
        wheel = flow_to_color(np.dstack([xx, yy]).astype(np.float32) * top, max_flow=top)
        wheel[np.hypot(xx, yy) > 1] = 1.0
        parts.append(
            _image(png_data_uri(wheel), f"legend: direction = hue, {top:.2f} px = rim", "legend")
        )
        hist = go.Figure(go.Histogram(x=_subsample(list(mags), 200_000), nbinsx=60))
        hist.update_layout(title="flow magnitude (px)", height=320, margin={"t": 40})
        parts.append(figure_html(hist))
        gt_dir = run_dir / "ground_truth"
        rows = []
        for f, flow in zip(files, flows, strict=True):
            gt_file = gt_dir / f.name
            if gt_file.is_file():
                gt = read_flo(gt_file)
                if gt.shape == flow.shape:
                    epe = np.hypot(*(flow - gt).transpose(2, 0, 1))
                    rows.append((f.name, evaluate_flow(flow, gt).epe, epe))
        if rows:
            scale = max(float(np.nanpercentile(np.stack([r[2] for r in rows]), 99)), 1e-3)
            name, _, epe = rows[0]
            heat = _heat(np.nan_to_num(epe) / scale)
            parts.append(_image(png_data_uri(heat), f"EPE map of {name} (white = {scale:.2f} px)"))
            parts.append(_table(["field", "EPE (px)"], [(n, f"{e:.3f}") for n, e, _ in rows]))
    return parts


def _heat(x: np.ndarray) -> np.ndarray:
    """Black-red-yellow-white map of values in [0, 1]."""
    x = np.clip(x, 0, 1)[..., None]
    return np.concatenate(
        [np.clip(3 * x, 0, 1), np.clip(3 * x - 1, 0, 1), np.clip(3 * x - 2, 0, 1)], axis=2
    )


def _table(header: list[str], rows: list) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _tracks_files(run_dir: Path) -> list[Path]:
    out = []
    for p in sorted(run_dir.rglob("*.npz")):
        try:
            with (
                open(p, "rb") as fh,
                np.load(fh, allow_pickle=False) as z,
            ):
                if "points" in z.files and z["points"].ndim == 3 and z["points"].shape[2] == 2:
                    out.append(p)
        except (OSError, ValueError):
            continue
    return out


@SECTIONS.register("tracks", summary="feature tracks: overlay video, track lengths")
def tracks_section(run_dir: Path) -> list[str]:
    """Overlay video (the command's own, or the tracks drawn alone) and track-length histogram."""
    import plotly.graph_objects as go

    from motion4d.track import load_tracks

    parts = []
    for path in _tracks_files(run_dir):
        tracks = load_tracks(path)
        vis = np.asarray(tracks.visible)
        lengths = vis.sum(axis=0)
        parts.append(
            f"<h3>Tracks: {html.escape(_relative(path, run_dir))} "
            f"({vis.shape[1]} tracks, {vis.shape[0]} frames)</h3>"
        )
        overlays = sorted(path.parent.glob("*overlay*.mp4"))
        if overlays:
            parts.append(_video(webm_data_uri(_mp4_frames(overlays[0])), overlays[0].name))
        else:
            parts.append(_video(webm_data_uri(_draw_tracks(tracks.points, vis)), "tracks"))
        hist = go.Figure(go.Histogram(x=lengths, nbinsx=min(50, max(int(lengths.max()), 1))))
        hist.update_layout(title="track length (frames visible)", height=320, margin={"t": 40})
        parts.append(figure_html(hist))
    return parts


def _draw_tracks(points: np.ndarray, visible: np.ndarray, tail: int = 10) -> list[np.ndarray]:
    import cv2

    pts = np.nan_to_num(points)
    w = int(np.nanmax(points[..., 0]) + 2) if np.isfinite(points).any() else 64
    h = int(np.nanmax(points[..., 1]) + 2) if np.isfinite(points).any() else 64
    w, h = max(w, 16), max(h, 16)
    rng = np.random.default_rng(0)
    colours = rng.integers(64, 256, size=(points.shape[1], 3)).tolist()
    frames = []
    for t in _subsample(list(range(points.shape[0]))):
        canvas = np.zeros((h, w, 3), np.uint8)
        for n in np.flatnonzero(visible[t]):
            hist = [s for s in range(max(0, t - tail), t + 1) if visible[s, n]]
            poly = pts[hist, n].round().astype(np.int32)
            cv2.polylines(canvas, [poly], False, colours[n], 1)
            cv2.circle(canvas, tuple(int(v) for v in pts[t, n].round()), 2, colours[n], -1)
        frames.append(canvas)
    return frames


_LABELS = re.compile(r"labels_(\d+)\.png$")


@SECTIONS.register("segments", summary="motion segments: overlay video, layer area over time")
def segments_section(run_dir: Path) -> list[str]:
    """Overlay video and the area of each layer over time."""
    import cv2
    import plotly.graph_objects as go

    parts = []
    dirs = sorted({p.parent for p in run_dir.rglob("labels_*.png") if _LABELS.search(p.name)})
    for folder in dirs:
        files = sorted(p for p in folder.glob("labels_*.png") if _LABELS.search(p.name))
        codes = [cv2.imread(str(f), cv2.IMREAD_UNCHANGED) for f in files]
        codes = [c for c in codes if c is not None and c.ndim == 2]
        if not codes:
            continue
        parts.append(
            f"<h3>Segments: {html.escape(_relative(folder, run_dir))} ({len(codes)} frames)</h3>"
        )
        overlay = folder / "overlay.mp4"
        if overlay.is_file():
            parts.append(_video(webm_data_uri(_mp4_frames(overlay)), "overlay.mp4"))
        ids = sorted(set(np.unique(np.stack(codes)).tolist()) - {255})
        fig = go.Figure()
        for k in ids:
            area = [float((c == k).mean()) for c in codes]
            fig.add_trace(go.Scatter(y=area, mode="lines", name="background" if k == 0 else f"{k}"))
        fig.update_layout(
            title="layer area (fraction of the frame)",
            xaxis_title="frame",
            height=320,
            margin={"t": 40},
        )
        parts.append(figure_html(fig))
    return parts


@SECTIONS.register("fourd", summary="4D models: Gaussians at a time slider, trajectories")
def fourd_section(run_dir: Path) -> list[str]:
    """An interactive 3D view of the Gaussian centres at each time, trajectories as polylines."""
    import plotly.graph_objects as go

    parts = []
    for path in sorted(run_dir.rglob("trajectories.npz")):
        with (
            open(path, "rb") as fh,
            np.load(fh, allow_pickle=False) as z,
        ):
            if "means" not in z.files:
                continue
            means = np.asarray(z["means"], np.float64)
            times = np.asarray(z["times"]) if "times" in z.files else np.arange(len(means))
        if means.ndim != 3 or means.shape[2] != 3 or not len(means):
            continue
        parts.append(
            f"<h3>4D model: {html.escape(_relative(path.parent, run_dir))} "
            f"({means.shape[1]} Gaussians, {means.shape[0]} times)</h3>"
        )
        parts.append(figure_html(_fourd_figure(go, means, times)))
    return parts


def _fourd_figure(go, means: np.ndarray, times: np.ndarray, max_points: int = 4000):
    rng = np.random.default_rng(0)
    n = means.shape[1]
    keep = np.sort(rng.choice(n, min(n, max_points), replace=False))
    pts = means[:, keep]
    colour = pts[0, :, 2]
    lines = keep[: min(len(keep), 150)]
    paths = means[:, lines]
    lx = np.concatenate([np.append(paths[:, i, 0], np.nan) for i in range(len(lines))])
    ly = np.concatenate([np.append(paths[:, i, 1], np.nan) for i in range(len(lines))])
    lz = np.concatenate([np.append(paths[:, i, 2], np.nan) for i in range(len(lines))])
    trail = go.Scatter3d(
        x=lx, y=ly, z=lz, mode="lines", line={"width": 1, "color": "#888"}, name="trajectories"
    )

    def cloud(t):
        return go.Scatter3d(
            x=pts[t, :, 0],
            y=pts[t, :, 1],
            z=pts[t, :, 2],
            mode="markers",
            marker={"size": 2, "color": colour, "colorscale": "Viridis"},
            name="Gaussians",
        )

    frames = [
        go.Frame(data=[cloud(t), trail], name=f"{float(times[t]):.3f}") for t in range(len(pts))
    ]
    steps = [
        {
            "label": f.name,
            "method": "animate",
            "args": [[f.name], {"mode": "immediate", "frame": {"duration": 0, "redraw": True}}],
        }
        for f in frames
    ]
    fig = go.Figure(data=[cloud(0), trail], frames=frames)
    fig.update_layout(
        height=560,
        margin={"t": 30},
        scene={"aspectmode": "data"},
        sliders=[{"steps": steps, "currentvalue": {"prefix": "t = "}}],
    )
    return fig


@SECTIONS.register("tables", summary="benchmark tables: markdown tables and batch summaries")
def tables_section(run_dir: Path) -> list[str]:
    """Markdown tables (benchmark outputs) and batch summaries, as HTML tables."""
    parts = []
    for path in sorted(run_dir.rglob("*.md")):
        rows = [ln.strip() for ln in path.read_text(errors="replace").splitlines()]
        rows = [r for r in rows if r.startswith("|") and r.endswith("|")]
        cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
        cells = [c for c in cells if not all(re.fullmatch(r":?-{2,}:?", x) for x in c)]
        if len(cells) >= 2:
            parts.append(f"<h3>{html.escape(_relative(path, run_dir))}</h3>")
            parts.append(_table(cells[0], cells[1:]))
    for path in sorted(run_dir.rglob("batch_summary.json")):
        try:
            data = json.loads(path.read_text())
            items = data["items"]
        except (ValueError, KeyError, TypeError):
            continue
        parts.append(
            f"<h3>Batch {html.escape(str(data.get('pipeline', '')))}: "
            f"{html.escape(_relative(path, run_dir))}</h3>"
        )
        parts.append(
            _table(
                ["input", "status", "s", "error"],
                [
                    (
                        i.get("input"),
                        i.get("status"),
                        f"{i.get('seconds', 0):.2f}",
                        i.get("error") or "",
                    )
                    for i in items
                ],
            )
        )
    return parts
