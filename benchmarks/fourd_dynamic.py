"""Dynamic 4D models beside the static 3DGS baseline on the synthetic dynamic scenes.

For each scene of `motion4d.synth.dynamic_scene` (rigid, articulated, deforming, mixed)
rendered with `--views` training cameras at `--frames` times, every model of `--models`
is fitted in the same run (start points from the ground-truth depth, `--iters` steps)
and measured on the held-out split: a held-out camera (at the training height, between
two training cameras) at every training and mid-point time ("new view"), and the
training cameras at the mid-point times ("new time"). Reported per model: PSNR / SSIM
over the whole held-out split and per part, the median 3D trajectory error of the
Gaussians nearest to the ground-truth surface points (`trajectory_error`: displacement
error, so the match offset does not count) as a percentage of the scene extent (the
diagonal of the bounding box of the moving points over all times), fit seconds, render
frames per second at 128 px, and the load average. `--monocular` repeats the dynamic
models on one orbiting camera (`views=1`).

``--suite mujoco``: every model of `--models` on the MuJoCo scenes of ``--data`` (D-NeRF
layout, one of 12 fixed cameras per time, no depth or points) read at ``--max-size``
px, scored (PSNR / SSIM) on ``transforms_test.json`` (held-out times). Every model
starts from the same points, those of the whole sequence
(`motion4d.fourd.initialization.sequence_points`: triangulation and stereo over all
the training views), computed once per scene and timed apart.

Usage::

    python benchmarks/fourd_dynamic.py [--scenes rigid,mixed] [--iters 1000] [--size 96]
    python benchmarks/fourd_dynamic.py --suite mujoco --data ../shared/data/fourd --iters 300
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from motion4d.fourd.data import SceneData, load_scene, scale_camera
from motion4d.fourd.initialization import sequence_points
from motion4d.fourd.metrics import psnr, ssim_metric
from motion4d.fourd.model import MODELS
from motion4d.geometry.motion_fields import Particles, trajectory_error
from motion4d.io.scene import scene_folders
from motion4d.synth.dynamic_scene import make_dynamic_scene

import torch  # isort: skip


def _scene_data(sc) -> SceneData:
    return SceneData.from_views(sc.train, name=sc.name)


def held_out_scores(model, sc, size: int = 128, frames: int = 5) -> tuple[dict, list, float]:
    """PSNR per held-out part ("new view" / "new time"), SSIMs, render fps at `size` px."""
    parts: dict[str, list] = {"new view": [], "new time": []}
    ss = []
    with torch.no_grad():
        for fr in sc.test:
            img = model.render(fr.camera, fr.time).color.clamp(0, 1).numpy()
            key = "new view" if "/hv" in fr.file_path else "new time"
            parts[key].append(psnr(img, fr.image))
            ss.append(ssim_metric(img, fr.image))
        cam = scale_camera(sc.test[0].camera, size, size)
        t0 = time.perf_counter()
        for t in np.linspace(0, 1, frames):
            model.render(cam, float(t))
        fps = frames / (time.perf_counter() - t0)
    return parts, ss, fps


def _evaluate(model, sc) -> dict:
    parts, ss, fps = held_out_scores(model, sc)
    est, times = model.trajectories(sc.track_times)
    err = trajectory_error(Particles(times, est), Particles(sc.track_times, sc.track_points))
    pts = sc.track_points.reshape(-1, 3)
    extent = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    allp = parts["new view"] + parts["new time"]
    return {
        "psnr": float(np.mean(allp)),
        "ssim": float(np.mean(ss)),
        "psnr_view": float(np.mean(parts["new view"])) if parts["new view"] else float("nan"),
        "psnr_time": float(np.mean(parts["new time"])) if parts["new time"] else float("nan"),
        "traj": float(np.median(err)),
        "traj_pct": 100 * float(np.median(err)) / extent,
        "fps": fps,
    }


def mujoco(args) -> None:
    """Every model of ``--models`` on the MuJoCo scenes, beside the static baseline."""
    names = None if args.scenes == parser_default_scenes else args.scenes
    try:
        scenes = scene_folders(Path(args.data) / "mujoco", names)
    except FileNotFoundError as err:
        raise SystemExit(str(err)) from None
    print(f"MuJoCo scenes at max {args.max_size} px, iters {args.iters}, seed {args.seed}")
    print(
        "\n| scene | size | start (s) | model | Gaussians | fit s | load "
        "| train PSNR dB | held-out PSNR dB | held-out SSIM |"
    )
    print("|---|---|---|---|---:|---:|---|---:|---:|---:|")
    for d in scenes:
        train = load_scene(d, "train", max_size=args.max_size)
        test = load_scene(d, "test", max_size=args.max_size)
        t0 = time.perf_counter()
        cached = Path(args.cache) / f"start_{d.name}_{args.max_size}_{args.num_init}.npz"
        if args.cache and cached.is_file():  # the same start, computed by an earlier run
            with np.load(cached) as z:
                train = replace(train, points=z["points"], colors=z["colors"])
                source, took = str(z["source"]), float(z["seconds"])
        else:
            train, source = sequence_points(train, num=args.num_init, rng=args.seed)
            took = time.perf_counter() - t0
            if args.cache:
                np.savez(
                    cached, points=train.points, colors=train.colors, source=source, seconds=took
                )
        start = f"{source} ({took:.0f})"
        for model_name in args.models.split(","):
            cls = MODELS.get(model_name).function
            load0 = os.getloadavg()[0]
            t0 = time.perf_counter()
            try:
                model = cls.fit(
                    train,
                    iters=args.iters,
                    seed=args.seed,
                    num_init=args.num_init,
                    max_gaussians=args.max_gaussians,
                )
            except ValueError as err:  # e.g. scaffold without depth: report, go on
                print(f"| {d.name} | | {start} | {model_name} | failed: {err} |", flush=True)
                continue
            fit_s = time.perf_counter() - t0
            load1 = os.getloadavg()[0]
            scores = []
            with torch.no_grad():
                for split in (train, test):
                    ps, ss = [], []
                    for img, cam, t in zip(split.images, split.cameras, split.times, strict=True):
                        out = model.render(cam, float(t)).color.clamp(0, 1).numpy()
                        ps.append(psnr(out, img))
                        ss.append(ssim_metric(out, img))
                    scores.append((float(np.mean(ps)), float(np.mean(ss))))
            print(
                f"| {d.name} | {train.width}x{train.height} | {start} | {model_name} "
                f"| {len(model.means_at(0.0))} | {fit_s:.0f} | {load0:.1f}-{load1:.1f} "
                f"| {scores[0][0]:.2f} | {scores[1][0]:.2f} | {scores[1][1]:.3f} |",
                flush=True,
            )


parser_default_scenes = "rigid,articulated,deforming,mixed"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", choices=("synthetic", "mujoco"), default="synthetic")
    parser.add_argument("--data", default="../shared/data/fourd")
    parser.add_argument("--max-size", type=int, default=200)
    parser.add_argument("--cache", default="", help="folder keeping the MuJoCo start points")
    parser.add_argument("--scenes", default=parser_default_scenes)
    parser.add_argument("--models", default="static,dynamic3d,gauss4d")
    parser.add_argument("--size", type=int, default=96)
    parser.add_argument("--views", type=int, default=4)
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--iters", type=int, default=1000)
    parser.add_argument("--num-init", type=int, default=6000)
    parser.add_argument("--max-gaussians", type=int, default=30000)
    parser.add_argument("--monocular", default="", help="scenes to repeat with one camera")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.suite == "mujoco":
        mujoco(args)
        return
    print(
        f"size {args.size} px, {args.frames} training times, iters {args.iters}, "
        f"start points {args.num_init} (ground-truth depth), cpu count {os.cpu_count()}"
    )
    print(
        "\n| scene | views | model | Gaussians | fit s | load | PSNR dB | new view dB "
        "| new time dB | SSIM | traj. median | traj. % extent | fps 128 px |"
    )
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    runs = [(s, args.views, m) for s in args.scenes.split(",") if s for m in args.models.split(",")]
    runs += [(s, 1, m) for s in args.monocular.split(",") if s for m in args.models.split(",")]
    cache: dict = {}
    for name, views, model_name in runs:
        if (name, views) not in cache:
            sc = make_dynamic_scene(
                name,
                views=views,
                frames=args.frames,
                size=args.size,
                test_views=1,
                test_height=1.6,
                rng=args.seed,
            )
            cache = {(name, views): (sc, _scene_data(sc))}
        sc, data = cache[(name, views)]
        cls = MODELS.get(model_name).function
        opts = {"num_init": args.num_init, "max_gaussians": args.max_gaussians}
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        try:
            model = cls.fit(data, iters=args.iters, seed=args.seed, init="depth", **opts)
        except Exception as err:  # report the failure, keep measuring the others
            print(f"| {name} | {views} | {model_name} | failed: {err} |", flush=True)
            continue
        fit_s = time.perf_counter() - t0
        load1 = os.getloadavg()[0]
        r = _evaluate(model, sc)
        n = len(model.means_at(0.0))
        print(
            f"| {name} | {views} | {model_name} | {n} | {fit_s:.0f} | {load0:.1f}-{load1:.1f} "
            f"| {r['psnr']:.2f} | {r['psnr_view']:.2f} | {r['psnr_time']:.2f} | {r['ssim']:.3f} "
            f"| {r['traj']:.4f} | {r['traj_pct']:.2f} | {r['fps']:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
