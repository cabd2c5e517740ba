"""4D commands: ``synth-scene``, ``fit4d`` and ``render4d``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from motion4d.cli.app import UserError, app, console, progress_iter


@app.command("synth-scene")
def synth_scene(
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Output folder (new or empty).")
    ] = None,
    scene: Annotated[
        str, typer.Option("--scene", help="Scene name (see --list-scenes).")
    ] = "mixed",
    views: Annotated[int, typer.Option("--views", help="Training cameras (1 = monocular).")] = 4,
    frames: Annotated[int, typer.Option("--frames", help="Training times.")] = 8,
    size: Annotated[int, typer.Option("--size", help="Image size in pixels.")] = 128,
    camera_motion: Annotated[
        str | None, typer.Option("--camera-motion", help="static or orbit.")
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the tracked points.")] = 0,
    list_scenes: Annotated[
        bool, typer.Option("--list-scenes", help="List scenes and exit.")
    ] = False,
) -> None:
    """Render a synthetic dynamic scene in the D-NeRF transforms.json layout."""
    from motion4d.synth.dynamic_scene import SCENES, make_dynamic_scene, write_dynamic_scene

    if list_scenes:
        for name, text in SCENES.items():
            console.print(f"{name}: {text}", highlight=False)
        return
    if output is None:
        raise UserError("missing option -o / --output")
    if output.exists() and (not output.is_dir() or any(output.iterdir())):
        raise UserError(f"output folder {str(output)!r} exists and is not empty")
    sc = make_dynamic_scene(
        scene, views=views, frames=frames, size=size, camera_motion=camera_motion, rng=seed
    )
    write_dynamic_scene(output, sc)
    console.print(
        f"wrote {len(sc.train)} training and {len(sc.test)} test frames of {scene!r} to {output}",
        highlight=False,
    )


def _init_points(split, images, *, per_view: int, seed: int):
    """Coloured points from the training frames' depth maps; None when one has none."""
    import numpy as np

    from motion4d.fourd.gaussians import points_from_depth

    depths = []
    for fr, img in zip(split.frames, images, strict=True):
        if fr.depth_path is None or not fr.depth_path.is_file():
            return None
        depth = np.load(fr.depth_path)
        if depth.shape != img.shape[:2]:
            raise UserError(f"depth map {str(fr.depth_path)!r} does not match its image size")
        depths.append(depth)
    cams = [fr.camera for fr in split.frames]
    return points_from_depth(cams, depths, images, per_view=per_view, rng=seed)


def _sparse_points(split, *, max_points: int):
    """SfM points named by the file's ``ply_file_path`` (nerfstudio), colours in [0, 1]."""
    import numpy as np

    from motion4d.io.ply import read_point_ply

    xyz, rgb = read_point_ply(split.path.parent / split.meta["ply_file_path"])
    if len(xyz) < 4:
        return None
    if len(xyz) > max_points:
        keep = np.random.default_rng(0).choice(len(xyz), max_points, replace=False)
        xyz, rgb = xyz[keep], rgb[keep] if rgb is not None else None
    colors = rgb.astype(np.float32) / 255.0 if rgb is not None else None
    return xyz.astype(np.float32), colors


@app.command("fit4d")
def fit4d(
    scene_dir: Annotated[Path, typer.Argument(help="Scene folder with transforms_train.json.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder for the model.")],
    model: Annotated[str, typer.Option("--model", help="Model type (static).")] = "static",
    iters: Annotated[int, typer.Option("--iters", help="Optimisation steps.")] = 2000,
    init: Annotated[
        str,
        typer.Option(
            "--init",
            help="auto (depth, else ply_file_path points, else random), depth or random.",
        ),
    ] = "auto",
    num_init: Annotated[int, typer.Option("--num-init", help="Initial Gaussians.")] = 20000,
    seed: Annotated[int, typer.Option("--seed")] = 0,
) -> None:
    """Fit a Gaussian model to a scene; writes OUT/gaussians.ply and OUT/model.npz."""
    import numpy as np

    from motion4d.fourd.gaussians import (
        DensifyStrategy,
        FitConfig,
        Gaussians,
        fit_static,
        save_model,
    )
    from motion4d.io.ply import write_gaussian_ply
    from motion4d.io.scene import find_transforms, load_split_images, read_transforms

    if model != "static":
        raise UserError(f"--model must be 'static'; got {model!r}")
    if init not in ("auto", "depth", "random"):
        raise UserError(f"--init must be auto, depth or random; got {init!r}")
    if iters < 1:
        raise UserError(f"--iters must be >= 1; got {iters}")
    if output.exists() and not output.is_dir():
        raise UserError(f"output {str(output)!r} is not a folder")
    split = read_transforms(find_transforms(scene_dir, "train"))
    images = load_split_images(split)
    cams = [f.camera for f in split.frames]
    pc = None
    if init in ("auto", "depth"):
        pc = _init_points(split, images, per_view=max(num_init // len(cams), 1), seed=seed)
        if pc is None and init == "depth":
            raise UserError("--init depth needs depth_file_path for every training frame")
    if pc is None and init == "auto" and isinstance(split.meta.get("ply_file_path"), str):
        pc = _sparse_points(split, max_points=num_init)
    if pc is not None:
        gauss = Gaussians.from_points(*pc, rng=seed)
    else:
        centres = np.array([-(c.R.T @ c.t) for c in cams])
        r = np.linalg.norm(centres - centres.mean(0), axis=1).max()
        lo, hi = centres.mean(0) - r, centres.mean(0) + r
        gauss = Gaussians.random((lo, hi), num_init, rng=seed)
    stop = int(0.6 * iters)
    cfg = FitConfig(
        iters=iters, seed=seed, densify=DensifyStrategy(start=min(100, stop), stop=stop, every=100)
    )
    bar = progress_iter(range(iters), description="fit4d", total=iters)

    def tick(step: int, loss: float) -> None:
        next(bar, None)

    result = fit_static(images, cams, gauss, config=cfg, callback=tick)
    for _ in bar:
        pass
    output.mkdir(parents=True, exist_ok=True)
    write_gaussian_ply(output / "gaussians.ply", result.gaussians.to_ply())
    save_model(
        output / "model.npz",
        result.gaussians,
        scene=str(scene_dir),
        iters=iters,
        width=split.width,
        height=split.height,
        background=list(cfg.background),
    )
    console.print(
        f"fitted {len(result.gaussians)} Gaussians, final loss "
        f"{result.losses[-1]:.4f}; wrote {output}/gaussians.ply and model.npz",
        highlight=False,
    )


@app.command("render4d")
def render4d(
    model_dir: Annotated[Path, typer.Argument(help="Folder written by fit4d (or a model.npz).")],
    transforms: Annotated[Path, typer.Option("--transforms", help="transforms_*.json to render.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder for the PNGs.")],
) -> None:
    """Render a fitted model at every camera and time of a transforms file."""
    import torch

    from motion4d.fourd.gaussians import load_model
    from motion4d.io.image import write_image
    from motion4d.io.scene import read_transforms

    path = model_dir / "model.npz" if model_dir.is_dir() else model_dir
    gauss, meta = load_model(path)
    split = read_transforms(transforms, check_images=False)
    bg = torch.tensor(meta.get("background", [0.0, 0.0, 0.0]), dtype=torch.float32)
    targets = []
    for fr in split.frames:
        rel = Path(fr.file_path)
        if rel.is_absolute() or ".." in rel.parts:
            raise UserError(f"file_path {fr.file_path!r} must be relative, without '..'")
        name = rel if rel.suffix.lower() == ".png" else rel.with_name(rel.name + ".png")
        targets.append(output / name)
    for fr, target in progress_iter(
        zip(split.frames, targets, strict=True), description="render4d", total=len(targets)
    ):
        with torch.no_grad():
            img = gauss.render(fr.camera, background=bg).color.clamp(0, 1).numpy()
        target.parent.mkdir(parents=True, exist_ok=True)
        write_image(target, img)
    console.print(f"rendered {len(targets)} frames to {output}", highlight=False)
