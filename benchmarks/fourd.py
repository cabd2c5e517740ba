"""Static 3DGS that generalises: held-out PSNR of each change of the recipe, and MuJoCo.

Two suites, every number with its resolution:

``--suite spheres`` (default): the held-out-style static scene of issue 12, rendered
by `motion4d.synth` (``spheres``: three textured spheres before a distant textured
sky, 12 training views 30 degrees apart on a ring, 12 test views halfway between, at
`--size` px), written to disk in the D-NeRF layout and read back with
`motion4d.fourd.load_scene` like ``fit4d`` does. Variants (``--variants``), each a
change on top of the previous unless marked:

* ``before``: what ``fit4d`` did before: 20000 points uniform in the cameras' box, black
  background, no opacity reset (it never fired), no pruning of large Gaussians;
* ``frustum`` / ``triangulate`` / ``stereo`` / ``auto`` / ``depth``: ``before`` with
  that start (`motion4d.fourd.initial_points`; ``auto`` is what ``fit4d`` does on a
  scene without points or depth: triangulated + stereo points topped up with
  common-view points; ``depth`` uses the ground-truth depth maps, a reference real
  data lacks);
* ``+reset``: ``auto`` + the opacity reset;
* ``+prune``: ``+reset`` + pruning of large / screen-filling Gaussians (the default:
  a Gaussian seen only from beyond the scene extent is measured against its nearest
  camera depth, and the screen-size rule applies to the nearer ones only);
* ``+prune-extent``: ``+prune`` with the rules of 3DGS (world size 0.1 x the scene
  extent and the screen-size rule for every Gaussian: both delete the far sky);
* ``+prune-all2d``: ``+prune`` with the screen-size rule for every Gaussian;
* ``+prune-no2d``: ``+prune`` without the screen-size rule.

The held-out PSNR is also split into sky pixels (ground-truth camera depth > 6) and
object pixels.

``--suite mujoco``: the two MuJoCo scenes of ``--data`` (D-NeRF layout, 12 fixed
cameras, one per time) at ``--max-size`` px, static baseline (``fit4d`` defaults)
on the dataset's white background against black, scored on ``transforms_test.json``.

``--set name=value,...`` changes `DensifyStrategy` fields of every variant's schedule
(`static_fit_config`); ``CPU s`` is the fit's process time (the start excluded), the
number to read on a loaded machine.

Usage::

    python benchmarks/fourd.py --suite spheres --size 128 --iters 2000 --budget 300
    python benchmarks/fourd.py --iters 2000 --budget 1e5 --variants +prune --scene static
    python benchmarks/fourd.py --suite mujoco --data ../shared/data/fourd --max-size 200
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from motion4d.fourd import (  # before torch: sets OMP_WAIT_POLICY
    DensifyStrategy,
    Gaussians,
    StaticModel,
    fit_static,
    initial_points,
    load_scene,
    psnr,
    ssim_metric,
    static_fit_config,
)
from motion4d.io.scene import scene_folders
from motion4d.synth.dynamic_scene import make_dynamic_scene, write_dynamic_scene

import torch  # isort: skip

VARIANTS = {
    # name: (init, background, reset_every, prune_large)
    "before": ("box", "black", 0, False),
    "frustum": ("frustum", "black", 0, False),
    "triangulate": ("triangulate", "black", 0, False),
    "stereo": ("stereo", "black", 0, False),
    "auto": ("auto-nodepth", "black", 0, False),
    "depth": ("depth", "black", 0, False),
    "+reset": ("auto-nodepth", "black", None, False),
    "+prune": ("auto-nodepth", "black", None, True),
    "+prune-extent": ("auto-nodepth", "black", None, "extent"),
    "+prune-no2d": ("auto-nodepth", "black", None, "no2d"),
    "+prune-all2d": ("auto-nodepth", "black", None, "all2d"),
}


class _All2dRule(DensifyStrategy):
    """The screen-size prune for every Gaussian, the far ones included (as in 3DGS)."""

    def prune_mask(self, params, state, extent, step):
        drop = super().prune_mask(params, state, extent, step)
        if self.prunes_large_at(step) and self.prune_scale2d is not None:
            drop |= state["radius"] > self.prune_scale2d
        return drop


class _ExtentRule(DensifyStrategy):
    """3DGS's world-size prune: no nearest-depth statistic, so 0.1 x extent for all."""

    def initialize_state(self, n):
        state = super().initialize_state(n)
        del state["depth"]
        return state


class _Budget(Exception):
    pass


def _box_start(scene, num, seed):
    cams = scene.cameras
    centres = np.array([-(c.R.T @ c.t) for c in cams])
    r = np.linalg.norm(centres - centres.mean(0), axis=1).max()
    lo, hi = centres.mean(0) - r, centres.mean(0) + r
    return Gaussians.random((lo, hi), num, rng=seed)


def _score(model, test):
    ps, ss = [], []
    with torch.no_grad():
        for img, cam, t in zip(test.images, test.cameras, test.times, strict=True):
            out = model.render(cam, float(t)).color.clamp(0, 1).numpy()
            ps.append(psnr(out, img))
            ss.append(ssim_metric(out, img))
    return float(np.mean(ps)), float(np.mean(ss))


def _split_score(model, views, far=6.0):
    """Held-out PSNR on sky pixels (true camera depth > `far`) and on the others."""
    err = {True: [], False: []}
    with torch.no_grad():
        for v in views:
            out = model.render(v.camera, float(v.time)).color.clamp(0, 1).numpy()
            e = ((out - v.image) ** 2).mean(-1)
            for sky in (True, False):
                err[sky].append(e[(v.depth > far) == sky])
    return tuple(10 * np.log10(1 / max(np.concatenate(err[k]).mean(), 1e-10)) for k in (1, 0))


def fit_variant(
    train, init, background, reset_every, prune_large, iters, budget, seed, num, overrides=None
):
    """Fit one variant; returns (model, iterations done, (wall s, CPU s), init source, #init).

    `overrides` are `DensifyStrategy` fields given to `static_fit_config` (``--set``).
    """
    bg = {"black": (0.0, 0.0, 0.0), "white": (1.0, 1.0, 1.0), "dataset": train.background}
    densify = {"reset_every": reset_every, **(overrides or {})}
    if not prune_large:
        densify.update(prune_scale3d=None, prune_scale2d=None)
    elif prune_large == "no2d":
        densify.update(prune_scale2d=None)
    cfg = static_fit_config(iters, background=bg[background], seed=seed, **densify)
    if prune_large in ("extent", "all2d"):
        rule = _ExtentRule if prune_large == "extent" else _All2dRule
        cfg = replace(cfg, densify=rule(**asdict(cfg.densify)))
    t0 = time.perf_counter()
    if init == "box":
        g, source = _box_start(train, num, seed), "box"
    elif init.startswith("auto"):  # what fit4d does (static: views of all times matched)
        flat = replace(train, times=np.zeros(len(train.times)))
        if init == "auto-nodepth":
            flat = replace(flat, depths=None)
        start = initial_points(flat, method="auto", num=num, rng=seed)
        g, source = Gaussians.from_points(start.points, start.colors, rng=seed), start.source
    else:
        start = initial_points(train, method=init, num=num, rng=seed)
        g, source = Gaussians.from_points(start.points, start.colors, rng=seed), start.source
    n0 = len(g)
    init_s = time.perf_counter() - t0
    t0 = time.perf_counter()  # the budget is for the fit; the start is timed apart
    c0 = time.process_time()
    done = [0]

    def cb(step, info):
        done[0] = step + 1
        if step % 200 == 0:
            cpu = time.process_time() - c0
            print(f"  step {step}: {info['num']} Gaussians, {cpu:.0f} CPU s", file=sys.stderr)
        if time.perf_counter() - t0 > budget:
            raise _Budget

    try:
        fit_static(train.images, train.cameras, g, config=cfg, callback=cb)
    except _Budget:
        for k in g.params:
            g.params[k] = g.params[k].detach()
    elapsed = time.perf_counter() - t0, time.process_time() - c0
    meta = {"background": list(cfg.background), "times": [0.0]}
    return StaticModel(g, meta), done[0], elapsed, f"{source} ({init_s:.0f} s)", n0


def spheres(args):
    sc = make_dynamic_scene(
        args.scene, views=12, frames=1, size=args.size, test_views=12, test_height=1.6
    )
    with tempfile.TemporaryDirectory() as tmp:
        write_dynamic_scene(Path(tmp) / "s", sc)
        train = load_scene(Path(tmp) / "s", "train")
        test = load_scene(Path(tmp) / "s", "test")
    print(f"{args.scene} scene, {args.size} px, 12 train / {len(test.images)} test views")
    print(
        "| variant | start | init points | iters done | Gaussians | fit s | CPU s | load "
        "| train PSNR dB | held-out PSNR dB | held-out SSIM | held-out sky dB "
        "| held-out objects dB |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|")
    for name in args.variants.split(","):
        init, bg, reset, prune = VARIANTS[name]
        l0 = os.getloadavg()[0]
        model, done, sec, source, n0 = fit_variant(
            train,
            init,
            bg,
            reset,
            prune,
            args.iters,
            args.budget,
            args.seed,
            args.num_init,
            _overrides(args.set),
        )
        l1 = os.getloadavg()[0]
        tr, _ = _score(model, train)
        te, se = _score(model, test)
        sky, obj = _split_score(model, sc.test)
        print(
            f"| {name} | {source} | {n0} | {done} | {len(model.gaussians)} | {sec[0]:.0f} | "
            f"{sec[1]:.0f} | "
            f"{l0:.1f}-{l1:.1f} | {tr:.2f} | {te:.2f} | {se:.3f} | {sky:.2f} | {obj:.2f} |",
            flush=True,
        )


def mujoco(args):
    try:
        scenes = scene_folders(Path(args.data) / "mujoco", args.scenes or None)
    except FileNotFoundError as err:
        raise SystemExit(str(err)) from None
    print(f"MuJoCo scenes at max {args.max_size} px, static baseline")
    print(
        "| scene | background | size | start | iters done | Gaussians | fit s | load "
        "| train PSNR dB | held-out PSNR dB | held-out SSIM |"
    )
    print("|---|---|---|---|---:|---:|---:|---|---:|---:|---:|")
    for d in scenes:
        for bg in args.backgrounds.split(","):
            bgc = None if bg == "dataset" else (0.0, 0.0, 0.0)
            train = load_scene(d, "train", max_size=args.max_size, background=bgc)
            test = load_scene(d, "test", max_size=args.max_size)  # scored on white (D-NeRF)
            l0 = os.getloadavg()[0]
            model, done, sec, source, _ = fit_variant(
                train,
                "auto",
                "dataset",
                None,
                True,
                args.iters,
                args.budget,
                args.seed,
                args.num_init,
            )
            l1 = os.getloadavg()[0]
            tr, _ = _score(model, train)
            te, se = _score(model, test)
            print(
                f"| {d.name} | {bg} {train.background[0]:.0f} | {train.width}x{train.height} | "
                f"{source} | {done} | {len(model.gaussians)} | {sec[0]:.0f} | {l0:.1f}-{l1:.1f} | "
                f"{tr:.2f} | {te:.2f} | {se:.3f} |",
                flush=True,
            )


def _overrides(text):
    """``--set`` text ``name=value,...`` as `DensifyStrategy` fields (numbers or None)."""
    out = {}
    for item in filter(None, text.split(",")):
        name, _, value = item.partition("=")
        out[name.strip()] = None if value.strip() == "None" else float(value)
        if out[name.strip()] is not None and out[name.strip()].is_integer():
            out[name.strip()] = int(out[name.strip()])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", choices=("spheres", "mujoco"), default="spheres")
    parser.add_argument("--data", default="../shared/data/fourd")
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--max-size", type=int, default=200)
    parser.add_argument("--iters", type=int, default=2000)
    parser.add_argument("--budget", type=float, default=300.0, help="seconds per fit")
    parser.add_argument("--num-init", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scene", default="spheres", help="synth scene of --suite spheres")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--variants", default="before,frustum,triangulate,stereo,auto,depth,+reset,+prune"
    )
    parser.add_argument(
        "--set", default="", help="DensifyStrategy fields for every variant: name=value,..."
    )
    parser.add_argument("--backgrounds", default="dataset,black")
    parser.add_argument("--scenes", default="", help="comma-separated MuJoCo scene names")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    spheres(args) if args.suite == "spheres" else mujoco(args)


if __name__ == "__main__":
    main()
