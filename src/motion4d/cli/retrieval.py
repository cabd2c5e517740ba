"""Sub-commands ``index`` and ``query``: object retrieval with a visual vocabulary."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from motion4d.cli.app import UserError, app, progress_iter, require_output, require_video


def _parse_box(text: str) -> tuple[float, float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 4:
        raise UserError(f"--box must be x,y,w,h (four numbers); got {text!r}")
    return values  # type: ignore[return-value]


@app.command("index")
def index_command(
    video: Annotated[
        str | None, typer.Argument(help="Video file, image folder or glob pattern.")
    ] = None,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Index file.")] = None,
    method: Annotated[str, typer.Option("--method", help="Regions: sift or mser.")] = "sift",
    words: Annotated[
        int | None, typer.Option("--words", help="Vocabulary size (automatic by default).")
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Random seed.")] = 0,
) -> None:
    """Index a video: tracked regions, visual words, tf-idf inverted file."""
    from motion4d.apps.retrieval import build_index, save_index
    from motion4d.io import VideoReader

    require_video(video)
    require_output(output)
    reader = VideoReader(video)
    index = build_index(
        reader,
        method=method,
        num_words=words,
        rng=seed,
        progress=lambda it: progress_iter(it, description="index", total=reader.frame_count),
    )
    save_index(index, output)
    typer.echo(
        f"wrote {output}: {index.num_frames} frames, {len(index.track_words)} tracks, "
        f"{len(index.vocabulary)} words ({int(index.stopped.sum())} stopped)"
    )


@app.command("query")
def query_command(
    index_path: Annotated[Path, typer.Argument(help="Index written by motion4d index.")],
    image: Annotated[Path, typer.Argument(help="Query image.")],
    box: Annotated[str, typer.Option("--box", help="Object region x,y,w,h in the image.")],
    results: Annotated[int, typer.Option("--results", "-n", help="Frames returned.")] = 10,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Find the frames (and tracks) of the indexed video showing the boxed object."""
    from motion4d.apps.retrieval import load_index, query_index
    from motion4d.io import read_image

    region = _parse_box(box)
    if not index_path.is_file():
        raise UserError(f"no such index: {str(index_path)!r}")
    index = load_index(index_path)
    img = read_image(image)
    hits = query_index(index, img, region, num_results=results)
    if as_json:
        typer.echo(
            json.dumps(
                [
                    {
                        "frame": h.frame,
                        "score": h.score,
                        "similarity": h.similarity,
                        "inliers": h.inliers,
                        "tracks": list(h.tracks),
                        "box": None if h.box is None else list(h.box),
                    }
                    for h in hits
                ]
            )
        )
        return
    if not hits:
        typer.echo("no frame matches")
    for h in hits:
        typer.echo(
            f"frame {h.frame:5d}  score {h.score:8.3f}  inliers {h.inliers:3d}  "
            f"similarity {h.similarity:.3f}  tracks {len(h.tracks)}"
        )
