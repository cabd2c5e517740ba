"""Sub-command: fit-motion (fit a 2D motion model to point correspondences)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    import numpy as np

from motion4d.cli.app import UserError, app


def load_matches(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read correspondences from an .npz (arrays ``src``, ``dst``) or a .csv (x0,y0,x1,y1).

    Parameters
    ----------
    path : Path
        The file; a .csv may start with a header row.

    Returns
    -------
    src, dst : ndarray of shape (N, 2), float64
    """
    import numpy as np

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"MATCHES file not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        try:
            with (
                open(path, "rb") as fh,
                np.load(fh, allow_pickle=False) as data,
            ):
                if "src" not in data or "dst" not in data:
                    raise UserError(
                        f"MATCHES .npz must hold arrays 'src' and 'dst'; got {sorted(data.files)}"
                    )
                src, dst = np.asarray(data["src"]), np.asarray(data["dst"])
        except (OSError, ValueError) as err:
            if isinstance(err, UserError):
                raise
            raise UserError(f"cannot read MATCHES {path} as .npz: {err}") from None
    elif suffix == ".csv":
        rows = []
        for k, line in enumerate(path.read_text().splitlines()):
            parts = [p.strip() for p in line.replace(";", ",").split(",")]
            if not line.strip():
                continue
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                if k == 0:
                    continue  # header
                raise UserError(f"MATCHES line {k + 1} is not numeric: {line!r}") from None
            if len(vals) != 4:
                raise UserError(
                    f"MATCHES line {k + 1} must have 4 values x0,y0,x1,y1; got {line!r}"
                )
            rows.append(vals)
        arr = np.asarray(rows, dtype=np.float64).reshape(-1, 4)
        src, dst = arr[:, :2], arr[:, 2:]
    else:
        raise UserError(f"MATCHES must be a .npz or .csv file; got {path.name}")
    if not (np.issubdtype(src.dtype, np.number) and np.issubdtype(dst.dtype, np.number)):
        raise UserError("MATCHES src and dst must be numeric arrays")
    return src.astype(np.float64), dst.astype(np.float64)


def fit_motion_json(
    src: np.ndarray,
    dst: np.ndarray,
    *,
    model: str,
    robust: str = "lo-ransac",
    threshold: float = 2.0,
    seed: int = 0,
) -> dict:
    """Fit `model` to correspondences; the dictionary printed by ``motion4d fit-motion``.

    Returns
    -------
    dict
        ``{"model", "matrix" (3 x 3 list), "inliers" (indices), "rmse" (pixels)}``.

    Raises
    ------
    ValueError
        Unknown model or robust mode, invalid points, or no model found.
    """
    import numpy as np

    from motion4d._validate import check_choice
    from motion4d.geometry import get_model, ransac

    cls = get_model(model)
    check_choice(robust, ("none", "ransac", "lo-ransac"), "--robust")
    if robust == "none":
        fitted = cls.estimate(src, dst)
        if not fitted:
            raise UserError(f"cannot fit a {model} model: {fitted.message}")
        res = fitted.residuals(src, dst)
        inliers = np.arange(len(res))
        rmse = float(np.sqrt(np.mean(res**2)))
    else:
        result = ransac(
            src, dst, cls, threshold=threshold, local_optimization=robust == "lo-ransac", rng=seed
        )
        if not result:
            raise UserError(f"cannot fit a {model} model: {result.message}")
        fitted = result.model
        inliers = result.inlier_indices
        rmse = result.rmse
    return {
        "model": model,
        "matrix": fitted.matrix.tolist(),
        "inliers": [int(i) for i in inliers],
        "rmse": rmse,
    }


@app.command("fit-motion")
def fit_motion(
    matches: Annotated[
        Path, typer.Argument(help="Correspondences: .npz with src, dst or .csv x0,y0,x1,y1.")
    ],
    model: Annotated[
        str, typer.Option(help="translation, euclidean, similarity, affine or homography.")
    ] = "homography",
    robust: Annotated[str, typer.Option(help="none, ransac or lo-ransac.")] = "lo-ransac",
    threshold: Annotated[float, typer.Option(help="Inlier threshold in pixels.")] = 2.0,
    seed: Annotated[int, typer.Option(help="Random seed of RANSAC.")] = 0,
) -> None:
    """Fit a 2D motion model to correspondences and print one JSON object."""
    src, dst = load_matches(matches)
    print(
        json.dumps(
            fit_motion_json(src, dst, model=model, robust=robust, threshold=threshold, seed=seed)
        )
    )
