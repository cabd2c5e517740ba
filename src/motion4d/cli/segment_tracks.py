"""Sub-command: segment-tracks (motion segmentation of trajectories)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import typer

from motion4d._validate import check_choice
from motion4d.cli.app import UserError, app, print_methods, progress_iter


@app.command("segment-tracks")
def segment_tracks_command(
    inputs: list[Path] = typer.Argument(  # noqa: B008
        None, help="Hopkins _truth.mat files, tracks .npz files, or directories of them."
    ),
    motions: int | None = typer.Option(
        None, "--motions", "-k", help="Number of motions (estimated when omitted)."
    ),
    method: str | None = typer.Option(
        None, "--method", "-m", help="Segmentation method (default: the first of --list-methods)."
    ),
    output_format: str = typer.Option("text", "--format", help="Output format: json or text."),
    seed: int = typer.Option(0, "--seed", help="Random seed."),
    list_methods: bool = typer.Option(
        False, "--list-methods", help="List the methods (default first) and exit."
    ),
) -> None:
    """Group feature trajectories into independently moving objects."""
    from motion4d.io.hopkins import find_trajectory_files, read_trajectories
    from motion4d.segment import METHODS, segment_tracks

    if list_methods:
        print_methods(METHODS)
        return
    if not inputs:
        raise UserError("give at least one INPUT (a .mat / .npz file or a directory)")
    method = METHODS.resolve(method)
    check_choice(output_format, ("json", "text"), "--format")
    if motions is not None and motions < 1:
        raise UserError(f"--motions must be >= 1; got {motions}")
    files: list[Path] = []
    for item in inputs:
        found = find_trajectory_files(item)
        if item.is_dir() and not found:
            raise UserError(f"no .mat or .npz trajectory file under {str(item)!r}")
        files.extend(found)
    for path in progress_iter(files, description="segmenting", total=len(files)):
        tracks, _ = read_trajectories(path)  # ground-truth labels are never used here
        start = time.perf_counter()
        try:
            result = segment_tracks(tracks, num_motions=motions, method=method, rng=seed)
        except (ValueError, TypeError) as err:
            raise UserError(f"{path}: {str(err).splitlines()[0]}") from None
        seconds = time.perf_counter() - start
        if not result:
            raise UserError(f"{path}: segmentation failed: {result.message}")
        labels = [int(v) for v in result.labels]
        if output_format == "json":
            print(
                json.dumps(
                    {
                        "input": str(path),
                        "method": method,
                        "labels": labels,
                        "seconds": round(seconds, 4),
                        "num_motions": int(result.num_motions),
                    }
                )
            )
        else:
            sizes = [labels.count(g) for g in range(int(result.num_motions))]
            print(
                f"{path}: {len(labels)} trajectories, {result.num_motions} motions "
                f"(sizes {' '.join(map(str, sizes))}), method {method}, {seconds:.2f} s"
            )
