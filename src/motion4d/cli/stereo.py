"""Sub-commands: ``stereo`` (disparity of a rectified pair) and ``eval-disparity``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from motion4d.cli.app import ListMethodsOption, UserError, app, print_methods, require_output


@app.command("stereo")
def stereo_command(
    left: Annotated[Path | None, typer.Argument(help="Left (reference) rectified image.")] = None,
    right: Annotated[Path | None, typer.Argument(help="Right rectified image.")] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Output disparity (.pfm).")
    ] = None,
    method: Annotated[str | None, typer.Option("--method", "-m", help="Stereo method.")] = None,
    max_disparity: Annotated[
        int, typer.Option("--max-disparity", help="Number of disparities searched (<= width).")
    ] = 64,
    list_methods: ListMethodsOption = False,
) -> None:
    """Compute the left view's disparity of a rectified stereo pair (x_right = x_left - d)."""
    from motion4d.geometry.stereo import STEREO_METHODS, check_stereo_pair

    if list_methods:
        print_methods(STEREO_METHODS)
        return
    name = STEREO_METHODS.resolve(method)
    if left is None or right is None:
        raise UserError("give two images: LEFT RIGHT")
    require_output(output)
    from motion4d.io import check_output_path, read_image, write_pfm

    check_output_path(output, "output")
    if output.suffix.lower() != ".pfm":
        raise UserError(f"output must be a .pfm file; got {str(output)!r}")
    a, b = read_image(left), read_image(right)
    if a.shape[:2] != b.shape[:2]:
        raise UserError(
            f"the images differ in size: {str(left)!r} is {a.shape[1]}x{a.shape[0]}, "
            f"{str(right)!r} is {b.shape[1]}x{b.shape[0]}"
        )
    check_stereo_pair(a, b, max_disparity)
    disparity = STEREO_METHODS.get(name)(a, b, max_disparity=max_disparity)
    write_pfm(output, disparity)
    typer.echo(f"wrote {output} ({name}, {a.shape[1]}x{a.shape[0]}, 0..{max_disparity - 1} px)")


@app.command("eval-disparity")
def eval_disparity_command(
    prediction: Annotated[Path, typer.Argument(help="Estimated disparity (.pfm or image).")],
    truth: Annotated[Path, typer.Argument(help="GT disparity of the left view (.pfm or image).")],
    truth_right: Annotated[
        Path | None,
        typer.Option("--gt-right", help="GT of the right view: occlusions by left-right check."),
    ] = None,
    gt_scale: Annotated[
        float,
        typer.Option("--gt-scale", help="GT value per pixel (Middlebury 2001: 8, Tsukuba 16)."),
    ] = 1.0,
    pred_scale: Annotated[
        float, typer.Option("--pred-scale", help="Prediction value per pixel.")
    ] = 1.0,
    json_output: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Bad-pixel rates (> 0.5, 1, 2, 4 px), EPE and coverage on all and non-occluded pixels.

    GT 0 or non-finite is unknown and left out; predictions without a value count as bad.
    The non-occluded mask is derived from the GT (z-buffer, or left-right check with
    --gt-right).
    """
    import numpy as np

    from motion4d.geometry.disparity_metrics import disparity_errors, nonoccluded_mask
    from motion4d.io import read_disparity

    pred = read_disparity(prediction, scale=pred_scale)
    gt = np.nan_to_num(read_disparity(truth, scale=gt_scale), nan=0.0)
    if pred.shape != gt.shape:
        raise UserError(
            f"prediction is {pred.shape[1]}x{pred.shape[0]} but ground truth is "
            f"{gt.shape[1]}x{gt.shape[0]}"
        )
    gr = None
    if truth_right is not None:
        gr = np.nan_to_num(read_disparity(truth_right, scale=gt_scale), nan=0.0)
    mask = nonoccluded_mask(gt, gr)
    res = {
        "all": disparity_errors(pred, gt).as_dict(),
        "nonocc": disparity_errors(pred, gt, mask).as_dict(),
    }
    if json_output:
        typer.echo(json.dumps(res))
        return
    for region, vals in res.items():
        bad = "  ".join(f"{k}={v:.2f}%" for k, v in vals.items() if k.startswith("bad_"))
        typer.echo(
            f"{region:>6}: {bad}  EPE={vals['epe']:.3f}px  coverage={vals['coverage']:.1f}%  "
            f"({int(vals['num_pixels'])} px)"
        )
