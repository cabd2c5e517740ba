"""Point-map global alignment (geometry.align_pointmaps) on synthetic moving-camera scenes.

Each scene of synth.dynamic_scene is rendered as a monocular video (one camera orbiting
0.8 rad over the sequence) with moving objects, exact depth and flow. Poses come from the
exact depth with correspondences from (a) the exact flow, (b) motion4d's default dense flow
on the rendered frames; moving points are masked by (1) the true static mask, (2) the
background of motion4d.segment (default method, run on the frames), (3) nothing.
Reported: the largest rotation error over the frames (degrees, against the true relative
poses, frame 0 as the world) and the ATE (RMS camera-centre error) in % of the camera
path's extent.

Usage: python benchmarks/pointmaps.py [--frames 8] [--size 96] [--scenes rigid,mixed]
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from motion4d.flow import estimate_flow
from motion4d.geometry.camera import backproject, camera_to_c2w, project
from motion4d.geometry.pointmaps import align_pointmaps
from motion4d.geometry.rotations import so3_log
from motion4d.segment import segment_video
from motion4d.synth.dynamic_scene import make_dynamic_scene


def true_static_masks(frames) -> np.ndarray:
    h, w = frames[0].depth.shape
    ys, xs = np.mgrid[0:h, 0:w]
    pix = np.column_stack([xs.ravel() + 0.5, ys.ravel() + 0.5]).astype(float)
    masks = []
    for a, b in itertools.pairwise(frames):
        uv, _ = project(b.camera, backproject(a.camera, pix, a.depth.ravel()))
        masks.append(np.linalg.norm(uv - (pix + a.flow.reshape(-1, 2)), axis=1) <= 0.3)
    masks.append(masks[-1])
    return np.stack([m.reshape(h, w) for m in masks])


def errors(c2w: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    rot = [np.degrees(np.linalg.norm(so3_log(a[:3, :3].T @ b[:3, :3])))
           for a, b in zip(c2w, gt, strict=True)]  # fmt: skip
    extent = float(np.ptp(gt[:, :3, 3], axis=0).max())
    ate = float(np.sqrt(np.mean(np.sum((c2w[:, :3, 3] - gt[:, :3, 3]) ** 2, axis=1))))
    return max(rot), 100 * ate / extent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--size", type=int, default=96)
    parser.add_argument("--scenes", default="rigid,articulated,deforming,mixed")
    args = parser.parse_args()
    print(f"# point-map alignment: monocular orbit, {args.frames} frames at {args.size} px\n")
    print("| scene | flow | mask | max rot err (deg) | ATE (% extent) | s |")
    print("|---|---|---|---|---|---|")
    for name in args.scenes.split(","):
        scene = make_dynamic_scene(name, views=1, frames=args.frames, size=args.size,
                                   samples=1, test_views=0)  # fmt: skip
        frames = list(scene.train)
        depths = np.stack([f.depth for f in frames])
        k = frames[0].camera.K
        gt = np.stack([camera_to_c2w(f.camera) for f in frames])
        gt = np.linalg.inv(gt[0]) @ gt
        images = [f.image for f in frames]
        flows = {"exact": [f.flow for f in frames[:-1]]}
        start = time.perf_counter()
        flows["motion4d"] = [estimate_flow(a, b) for a, b in itertools.pairwise(images)]
        flow_s = (time.perf_counter() - start) / (len(frames) - 1)
        epe = np.mean([np.nanmean(np.linalg.norm(e - f.flow, axis=2))
                       for e, f in zip(flows["motion4d"], frames[:-1], strict=False)])  # fmt: skip
        seg = segment_video(images)
        masks = {
            "true static": true_static_masks(frames),
            "motion4d.segment": seg.labels == 0,
            "none": None,
        }
        for (fname, fl), (mname, mask) in itertools.product(flows.items(), masks.items()):
            start = time.perf_counter()
            fit = align_pointmaps(depths, k, fl, static_masks=mask)
            secs = time.perf_counter() - start
            rot, ate = errors(fit.c2w, gt)
            print(f"| {name} | {fname} | {mname} | {rot:.3f} | {ate:.3f} | {secs:.2f} |")
        print(f"| {name} | (motion4d flow: EPE {epe:.2f} px, {flow_s:.2f} s / pair) | | | | |")


if __name__ == "__main__":
    main()
