"""4D commands: ``synth-scene``, ``fit4d``, ``render4d`` and ``export4d``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from motion4d.cli.app import UserError, app, console, progress_iter, require_output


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
    require_output(output)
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


def _max_size(value: int | None) -> int | None:
    if value is not None and value < 8:
        raise UserError(f"--max-size must be >= 8 pixels; got {value}")
    return value


def _parse_size(value: str | None) -> tuple[int, int] | None:
    if value is None:
        return None
    parts = value.lower().split("x")
    if len(parts) != 2 or not all(p.isdigit() and int(p) > 0 for p in parts):
        raise UserError(f"--size must be WIDTHxHEIGHT (e.g. 800x800); got {value!r}")
    return int(parts[0]), int(parts[1])


@app.command("fit4d")
def fit4d(
    scene_dir: Annotated[
        Path | None,
        typer.Argument(help="Scene folder (transforms_train.json or train_meta.json)."),
    ] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Output folder (new or empty).")
    ] = None,
    model: Annotated[
        str, typer.Option("--model", help="Model type (see --list-models).")
    ] = "static",
    iters: Annotated[int, typer.Option("--iters", help="Optimisation steps.")] = 2000,
    max_size: Annotated[
        int | None, typer.Option("--max-size", help="Downscale images to this longer side (px).")
    ] = None,
    init: Annotated[
        str, typer.Option("--init", help="auto, points, depth, triangulate or frustum.")
    ] = "auto",
    num_init: Annotated[int, typer.Option("--num-init", help="Most initial Gaussians.")] = 20000,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    list_models: Annotated[
        bool, typer.Option("--list-models", help="List model types and exit.")
    ] = False,
) -> None:
    """Fit a 4D model; writes OUT/model.npz, OUT/trajectories.npz and OUT/ply/*.ply."""
    from motion4d.cli.app import check_output_dir, print_methods
    from motion4d.fourd import INIT_METHODS, MODELS
    from motion4d.fourd.data import load_scene

    if list_models:
        print_methods(MODELS)
        return
    if scene_dir is None or output is None:
        raise UserError("fit4d needs a scene folder and -o / --output")
    try:
        cls = MODELS.get(model).function
        if init != "auto":
            INIT_METHODS.get(init)
    except ValueError as err:
        raise UserError(f"--{'model' if model not in MODELS else 'init'}: {err}") from None
    if iters < 1:
        raise UserError(f"--iters must be >= 1; got {iters}")
    if num_init < 2:
        raise UserError(f"--num-init must be >= 2; got {num_init}")
    check_output_dir(output)
    if output.is_dir() and any(output.iterdir()):
        raise UserError(f"output folder {str(output)!r} exists and is not empty")
    scene = load_scene(scene_dir, "train", max_size=_max_size(max_size))
    cls.check_scene(scene)
    info = {"loss": float("nan"), "psnr": float("nan"), "num": 0}
    bar = progress_iter(
        range(iters),
        description=f"fit4d {model}",
        total=iters,
        status=lambda: f"loss {info['loss']:.4f}  PSNR {info['psnr']:.2f} dB  N {info['num']}",
    )

    def tick(step: int, stats: dict) -> None:
        info.update(stats)
        next(bar, None)

    fitted = cls.fit(scene, iters=iters, seed=seed, callback=tick, init=init, num_init=num_init)
    for _ in bar:
        pass
    fitted.meta.setdefault("scene", str(scene_dir))
    fitted.meta["max_size"] = max_size
    write_model_outputs(output, fitted)
    n = len(fitted.gaussians_at(float(fitted.times[0])))
    console.print(
        f"fitted {model} ({n} Gaussians, {scene.width}x{scene.height} px, "
        f"{len(fitted.times)} times), final PSNR {info['psnr']:.2f} dB; wrote {output}",
        highlight=False,
    )


def write_model_outputs(output: Path, model) -> None:
    """OUT/model.npz, OUT/trajectories.npz (means (T, N, 3), times (T,)), OUT/ply/*.ply.

    One PLY per training time (``t0000.ply`` ...); a model that does not vary with
    time (``static``) writes only ``t0000.ply``, valid at every time.
    """
    import numpy as np

    from motion4d.io.atomic import atomic_path
    from motion4d.io.ply import write_gaussian_ply

    means, times = model.trajectories()
    output.mkdir(parents=True, exist_ok=True)
    (output / "ply").mkdir(exist_ok=True)
    for i, t in enumerate(times if model.time_varying else times[:1]):
        write_gaussian_ply(output / "ply" / f"t{i:04d}.ply", model.gaussians_at(float(t)).to_ply())
    with atomic_path(output / "trajectories.npz") as tmp, open(tmp, "wb") as fh:
        np.savez(fh, means=means.astype(np.float32), times=times)
    model.save(output / "model.npz")


def _render_name(file_path: str) -> Path:
    rel = Path(file_path)
    if rel.is_absolute() or ".." in rel.parts:
        raise UserError(f"file_path {file_path!r} must be relative, without '..'")
    if rel.suffix.lower() in (".png", ".jpg", ".jpeg", ".webp", ".exr"):
        return rel.with_suffix(".png")
    return rel.with_name(rel.name + ".png")


@app.command("render4d")
def render4d(
    model_dir: Annotated[Path, typer.Argument(help="Folder written by fit4d (or a model.npz).")],
    transforms: Annotated[
        Path, typer.Option("--transforms", help="transforms_*.json or *_meta.json to render.")
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder for the PNGs.")],
    model: Annotated[
        str | None, typer.Option("--model", help="Expected model type (refuses others).")
    ] = None,
    time: Annotated[
        float | None, typer.Option("--time", help="Render every camera at this time in [0, 1].")
    ] = None,
    max_size: Annotated[
        int | None, typer.Option("--max-size", help="Render at this longer side (px).")
    ] = None,
    size: Annotated[
        str | None, typer.Option("--size", help="WIDTHxHEIGHT when the file does not say.")
    ] = None,
) -> None:
    """Render a fitted model at every camera and time of a transforms / meta file."""
    import torch

    from motion4d.cli.app import check_output_dir
    from motion4d.fourd import load_model
    from motion4d.fourd.data import load_cameras
    from motion4d.io.image import write_image

    fitted = load_model(model_dir, model)
    if time is not None:
        fitted.check_time(time)
    split, cams = load_cameras(transforms, max_size=_max_size(max_size), size=_parse_size(size))
    check_output_dir(output)
    targets = [output / _render_name(fr.file_path) for fr in split.frames]
    for fr, cam, target in progress_iter(
        zip(split.frames, cams, targets, strict=True), description="render4d", total=len(targets)
    ):
        t = fr.time if time is None else time
        with torch.no_grad():
            img = fitted.render(cam, t).color.clamp(0, 1).numpy()
        target.parent.mkdir(parents=True, exist_ok=True)
        write_image(target, img)
    console.print(
        f"rendered {len(targets)} frames ({cams[0].width}x{cams[0].height} px) to {output}",
        highlight=False,
    )


@app.command("export4d")
def export4d(
    model_dir: Annotated[Path, typer.Argument(help="Folder written by fit4d (or a model.npz).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output file (npz) or folder.")],
    fmt: Annotated[
        str,
        typer.Option(
            "--format",
            help="ply-sequence (a folder of PLYs), npz (particles) or gvf (variation field).",
        ),
    ] = "npz",
    num_times: Annotated[
        int | None,
        typer.Option("--num-times", help="Sample this many times in [0, 1] (default: training)."),
    ] = None,
    latents: Annotated[int, typer.Option("--latents", help="gvf: latent tokens per time.")] = 32,
    latent_dim: Annotated[
        int, typer.Option("--latent-dim", help="gvf: floats per latent token.")
    ] = 8,
    gvf_iters: Annotated[
        int, typer.Option("--gvf-iters", help="gvf: autoencoder training steps.")
    ] = 1500,
) -> None:
    """Export a model's motion: Gaussians per time as PLYs, particles as npz, or gvf.

    ``--format gvf`` trains a Gaussian variation-field autoencoder on the model's own
    motion and writes a ``gvf`` model file (canonical Gaussians, latents, decoder
    weights) that ``render4d`` renders like any model.
    """
    import numpy as np

    from motion4d._validate import check_choice
    from motion4d.cli.app import check_output_dir
    from motion4d.fourd import load_model
    from motion4d.io.atomic import atomic_path, check_output_path
    from motion4d.io.ply import write_gaussian_ply

    check_choice(fmt, ("ply-sequence", "npz", "gvf"), "--format")
    if num_times is not None and num_times < 1:
        raise UserError(f"--num-times must be >= 1; got {num_times}")
    fitted = load_model(model_dir)
    if fmt == "gvf":
        _export_gvf(fitted, output, latents, latent_dim, gvf_iters)
        return
    times = None if num_times is None else np.linspace(0.0, 1.0, num_times)
    if fmt == "npz":
        check_output_path(output)
        means, ts = fitted.trajectories(times)
        with atomic_path(output) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, means=means.astype(np.float32), times=ts, model_type=fitted.model_type)
        console.print(f"wrote {means.shape[1]} particles at {len(ts)} times to {output}")
        return
    check_output_dir(output)
    ts = fitted.times if times is None else times
    output.mkdir(exist_ok=True)
    for i, t in enumerate(ts):
        write_gaussian_ply(output / f"t{i:04d}.ply", fitted.gaussians_at(float(t)).to_ply())
    console.print(f"wrote {len(ts)} PLY files to {output}", highlight=False)


def _export_gvf(fitted, output: Path, latents: int, latent_dim: int, iters: int) -> None:
    from motion4d.fourd.variation_field import GaussianVariationField, GVFConfig
    from motion4d.io.atomic import check_output_path

    try:
        cfg = GVFConfig(num_latents=latents, latent_dim=latent_dim, iters=iters)
    except (TypeError, ValueError) as err:
        raise UserError(f"gvf options: {err}") from None
    check_output_path(output)
    bar = progress_iter(range(iters), description="export4d gvf", total=iters)
    gvf = GaussianVariationField.from_model(
        fitted, cfg, callback=lambda step, info: next(bar, None)
    )
    for _ in bar:
        pass
    gvf.save(output)
    raw = gvf.canonical.params["means"].shape[0] * gvf.decode().shape[0] * gvf.scale.size
    console.print(
        f"wrote a gvf model ({gvf.stored_floats} motion floats, {raw / gvf.stored_floats:.1f}x "
        f"smaller than the raw per-time attributes) to {output}",
        highlight=False,
    )
