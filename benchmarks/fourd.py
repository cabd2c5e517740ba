"""Static 3DGS on the static synthetic scene: held-out PSNR / SSIM, fitting time, peak memory.

Renders ``static`` with `--views` training cameras and 4 held-out cameras at
`--size` px, initialises Gaussians from back-projected ground-truth depth (the
stand-in for SfM points), fits for `--iters` steps (or until `--budget` seconds)
and reports the held-out metrics twice: over the whole frame, and over the
pixels some training camera sees (co-visibility masked mPSNR / mSSIM of Gao et
al., NeurIPS 2022; the held-out cameras sit lower than the training ring, so
the top rows of their frames show sky that no training view contains). The
peak resident memory of the process (``ru_maxrss``) and the load average are
reported too; run with ``--size 256 --num-init 50000 --max-gaussians 50000
--iters 100`` for the memory target.

Usage::

    python benchmarks/fourd.py [--size 128] [--iters 1500] [--budget 300]
"""

from __future__ import annotations

import argparse
import os
import resource
import time

import numpy as np

from motion4d.fourd import (
    DensifyStrategy,
    FitConfig,
    Gaussians,
    fit_static,
    points_from_depth,
)
from motion4d.fourd.metrics import covisibility_mask, psnr, ssim_metric
from motion4d.synth.dynamic_scene import make_dynamic_scene

import torch  # isort: skip


class _Budget(Exception):
    pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="unused (synthetic scene)")
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--views", type=int, default=24)
    parser.add_argument("--iters", type=int, default=1500)
    parser.add_argument("--budget", type=float, default=300.0, help="seconds of fitting")
    parser.add_argument("--num-init", type=int, default=10000)
    parser.add_argument("--max-gaussians", type=int, default=40000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--test-height",
        type=float,
        default=1.3,
        help="height of the held-out cameras (training ring at 1.6)",
    )
    args = parser.parse_args()
    sc = make_dynamic_scene(
        "static",
        views=args.views,
        frames=1,
        size=args.size,
        test_views=4,
        test_height=args.test_height,
    )
    pts, cols = points_from_depth(
        [f.camera for f in sc.train],
        [f.depth for f in sc.train],
        [f.image for f in sc.train],
        per_view=max(args.num_init // len(sc.train), 1),
        rng=args.seed,
    )
    g = Gaussians.from_points(pts, cols, rng=args.seed)
    stop = int(0.6 * args.iters)
    strategy = DensifyStrategy(start=100, stop=stop, every=100, max_gaussians=args.max_gaussians)
    cfg = FitConfig(iters=args.iters, densify=strategy, seed=args.seed)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    done = [0]

    def cb(step: int, loss: float) -> None:
        done[0] = step + 1
        if time.perf_counter() - t0 > args.budget:
            raise _Budget

    try:
        fit_static(
            np.stack([f.image for f in sc.train]),
            [f.camera for f in sc.train],
            g,
            config=cfg,
            callback=cb,
        )
    except _Budget:
        for k in g.params:
            g.params[k] = g.params[k].detach()
    elapsed = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    train_depths = [f.depth for f in sc.train]
    train_cams = [f.camera for f in sc.train]
    ps, ss, mps, mss, cover = [], [], [], [], []
    with torch.no_grad():
        for fr in sc.test:
            img = g.render(fr.camera).color.clamp(0, 1).numpy()
            mask = covisibility_mask(fr.depth, fr.camera, train_depths, train_cams)
            ps.append(psnr(img, fr.image))
            ss.append(ssim_metric(img, fr.image))
            mps.append(psnr(img, fr.image, mask=mask))
            mss.append(ssim_metric(img, fr.image, mask=mask))
            cover.append(mask.mean())
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        "| size | views | test height | iters done | Gaussians | fit s | load | test PSNR dB "
        "| test SSIM | covisible % | test mPSNR dB | test mSSIM | peak MB |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    print(
        f"| {args.size} | {args.views} | {args.test_height} | {done[0]} | {len(g)} | "
        f"{elapsed:.0f} | {load0:.1f}-{load1:.1f} | {np.mean(ps):.2f} | {np.mean(ss):.3f} | "
        f"{100 * np.mean(cover):.1f} | {np.mean(mps):.2f} | {np.mean(mss):.3f} | {peak:.0f} |"
    )


if __name__ == "__main__":
    main()
