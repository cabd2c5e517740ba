"""Optical flow on Middlebury training pairs and on held-out synthetic large-motion pairs.

Runs every method registered in `motion4d.flow.METHODS` and, side by side in the same run,
OpenCV (Farneback, DIS ultrafast / fast / medium, contrib DualTVL1 and DeepFlow) and
scikit-image (TV-L1, ILK) on gray frame10 -> frame11 of each Middlebury sequence found under
``--data``, then on synthetic layered sequences from `motion4d.synth` with large motion
(velocities x6 and x15: up to about 20 and 50 px, with occlusions), noise and blur, and on
a small textured object moving 40 px (beyond what coarse-to-fine warping can follow): a
check that nothing is tuned to the few Middlebury pairs. Prints markdown
tables of mean EPE, AAE (Baker et al., IJCV 2011), Fl (KITTI: EPE > 3 px and > 5 % of the
true magnitude) and seconds per pair (wall and CPU), overall and per sequence.

Example::

    python benchmarks/flow_middlebury.py --data ../shared/data/middlebury
    python benchmarks/flow_middlebury.py --data DIR --methods variational,fast,cv2-dis-medium
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from motion4d.flow import evaluate_flow

FlowFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


# ---------------------------------------------------------------------------- methods
def motion4d_methods() -> dict[str, FlowFn]:
    import motion4d.flow
    from motion4d.flow.variational import VariationalFlowParams

    methods = {name: m.function for name, m in motion4d.flow.METHODS.items()}
    no_prior = VariationalFlowParams(matching=False)
    # the default without its large-displacement prior (the matching term), same run
    methods["variational-no-matching"] = lambda a, b: motion4d.flow.flow_variational(
        a, b, params=no_prior
    )
    return methods


def peer_methods() -> dict[str, FlowFn]:
    import cv2

    def farneback(a, b):
        return cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 3, 15, 3, 5, 1.2, 0)

    def dis(preset):
        inst = cv2.DISOpticalFlow_create(preset)
        return lambda a, b: inst.calc(a, b, None)

    def tvl1(a, b):
        return cv2.optflow.DualTVL1OpticalFlow_create().calc(a, b, None)

    deep = cv2.optflow.createOptFlow_DeepFlow()

    def deepflow(a, b):
        return deep.calc(a, b, None)

    def sk_tvl1(a, b):
        from skimage.registration import optical_flow_tvl1

        v, u = optical_flow_tvl1(a, b)
        return np.dstack([u, v]).astype(np.float32)

    def sk_ilk(a, b):
        from skimage.registration import optical_flow_ilk

        v, u = optical_flow_ilk(a, b)
        return np.dstack([u, v]).astype(np.float32)

    return {
        "cv2-farneback": farneback,
        "cv2-dis-ultrafast": dis(cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST),
        "cv2-dis-fast": dis(cv2.DISOPTICAL_FLOW_PRESET_FAST),
        "cv2-dis-medium": dis(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM),
        "cv2-dualtvl1": tvl1,
        "cv2-deepflow": deepflow,
        "skimage-tvl1": sk_tvl1,
        "skimage-ilk": sk_ilk,
    }


# ---------------------------------------------------------------------------- data
def middlebury_pairs(root: Path) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    import cv2

    from motion4d.io import read_flo

    pairs = []
    for seq in sorted(p for p in root.iterdir() if (p / "flow10.flo").is_file()):
        a = cv2.imread(str(seq / "frame10.png"), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(seq / "frame11.png"), cv2.IMREAD_GRAYSCALE)
        if a is None or b is None:
            continue
        pairs.append((seq.name, a, b, read_flo(seq / "flow10.flo")))
    return pairs


def synthetic_pairs(count: int, *, speed: float = 6.0) -> list[tuple[str, np.ndarray, ...]]:
    """Layered scenes with velocities and rotations scaled by `speed`, noise and blur."""
    import cv2

    from motion4d.synth import default_layers, make_layered_sequence

    pairs = []
    for seed in range(count):
        h, w = 240, 320
        layers = [
            dataclasses.replace(
                layer,
                velocity=(speed * layer.velocity[0], speed * layer.velocity[1]),
                rotation=speed * layer.rotation,
                zoom=layer.zoom**speed,
            )
            for layer in default_layers(h, w, rng=1000 + seed)
        ]
        seq = make_layered_sequence(
            height=h, width=w, num_frames=2, layers=layers, noise=0.01, color=False, rng=seed
        )
        frames = []
        for f in seq.frames:
            blurred = cv2.GaussianBlur(f, (0, 0), 0.8)
            frames.append(np.clip(blurred * 255.0 + 0.5, 0, 255).astype(np.uint8))
        pairs.append((f"synth{seed}", frames[0], frames[1], seq.flows[0]))
    return pairs


def small_object_pairs(count: int, *, shift: float = 40.0) -> list[tuple[str, np.ndarray, ...]]:
    """A 24 x 24 textured square moving `shift` px (beyond coarse-to-fine) over a background."""
    from motion4d.synth import Layer, make_layered_sequence

    pairs = []
    for seed in range(count):
        gen = np.random.default_rng(2000 + seed)
        h, w = 128, 192
        angle = gen.uniform(-0.5, 0.5)
        velocity = (shift * np.cos(angle), shift * np.sin(angle))
        layers = [
            Layer("full", (w / 2, h / 2), (1.0, 1.0), velocity=tuple(gen.uniform(-1.5, 1.5, 2)),
                  texture_seed=int(gen.integers(1 << 30))),
            Layer("rectangle", (50.0, 64.0), (12.0, 12.0), velocity=velocity,
                  texture_seed=int(gen.integers(1 << 30))),
        ]  # fmt: skip
        seq = make_layered_sequence(
            height=h, width=w, num_frames=2, layers=layers, noise=0.01, color=False, rng=seed
        )
        frames = [np.clip(f * 255.0 + 0.5, 0, 255).astype(np.uint8) for f in seq.frames]
        pairs.append((f"object{seed}", frames[0], frames[1], seq.flows[0]))
    return pairs


# ---------------------------------------------------------------------------- runner
def evaluate(
    methods: dict[str, FlowFn], pairs: list, *, repeat: int = 1
) -> dict[str, dict[str, tuple[float, float, float, float, float]]]:
    """Per method and pair: EPE, AAE, Fl (%), best wall and best CPU seconds of `repeat`.

    CPU seconds (`time.process_time`, all threads of the process) are the fairer speed
    measure on a shared machine, whose load stretches wall time.
    """
    results: dict[str, dict[str, tuple[float, float, float, float, float]]] = {}
    for name, fn in methods.items():
        a0, b0 = pairs[0][1], pairs[0][2]
        fn(a0[:64, :64].copy(), b0[:64, :64].copy())  # warm-up (numba compilation, caches)
        results[name] = {}
        for seq, a, b, gt in pairs:
            best = best_cpu = np.inf
            for _ in range(repeat):
                t0, c0 = time.perf_counter(), time.process_time()
                flow = np.asarray(fn(a, b), np.float32)
                best = min(best, time.perf_counter() - t0)
                best_cpu = min(best_cpu, time.process_time() - c0)
            err = evaluate_flow(flow, gt)
            results[name][seq] = (err.epe, err.aae, 100.0 * err.fl, best, best_cpu)
        print(f"  done {name}", file=sys.stderr, flush=True)
    return results


def table(results: dict, seqs: list[str], title: str) -> str:
    head = "| method | mean EPE | mean AAE (deg) | Fl (%) | s / pair | CPU s / pair | "
    head += " | ".join(f"{s} EPE" for s in seqs) + " |"
    lines = [f"### {title}", "", head, "|" + "---|" * (6 + len(seqs))]
    for name, per in results.items():
        vals = np.array([per[s] for s in seqs])
        cells = [f"{vals[:, 0].mean():.3f}", f"{vals[:, 1].mean():.2f}"]
        cells += [f"{vals[:, 2].mean():.2f}", f"{vals[:, 3].mean():.3f}"]
        cells += [f"{vals[:, 4].mean():.3f}"]
        cells += [f"{per[s][0]:.3f}" for s in seqs]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="Middlebury root folder")
    parser.add_argument("--methods", default="", help="comma-separated subset of method names")
    parser.add_argument("--synthetic", type=int, default=4, help="synthetic pairs (0: none)")
    parser.add_argument(
        "--speeds", default="6,15", help="comma-separated synthetic motion scales (one table each)"
    )
    parser.add_argument("--objects", type=int, default=3, help="small-object 40 px pairs (0: none)")
    parser.add_argument("--repeat", type=int, default=1, help="timing repeats (best of)")
    parser.add_argument(
        "--threads", type=int, default=0, help="threads of numba and OpenCV (0: their default)"
    )
    args = parser.parse_args(argv)
    if args.threads > 0:
        import cv2
        import numba

        cv2.setNumThreads(args.threads)
        numba.set_num_threads(args.threads)

    methods = motion4d_methods()
    methods.update(peer_methods())
    if args.methods:
        wanted = [m.strip() for m in args.methods.split(",") if m.strip()]
        unknown = [m for m in wanted if m not in methods]
        if unknown:
            parser.error(f"unknown methods {unknown}; choose from {sorted(methods)}")
        methods = {m: methods[m] for m in wanted}

    if args.data.is_dir():
        pairs = middlebury_pairs(args.data)
    else:
        pairs = []
        print(f"warning: {args.data} is not a folder; Middlebury skipped", file=sys.stderr)
    if pairs:
        res = evaluate(methods, pairs, repeat=args.repeat)
        seqs = [p[0] for p in pairs]
        print(table(res, seqs, f"Middlebury training, gray frame10 -> frame11 ({len(seqs)})"))
        print()
    speeds = [float(s) for s in args.speeds.split(",") if s.strip()] if args.synthetic else []
    for speed in speeds:
        syn = synthetic_pairs(args.synthetic, speed=speed)
        res = evaluate(methods, syn, repeat=args.repeat)
        seqs = [p[0] for p in syn]
        title = f"motion4d.synth held-out: 320x240, motion x{speed:g}, noise 0.01, blur 0.8"
        print(table(res, seqs, title))
        print()
    if args.objects > 0:
        obj = small_object_pairs(args.objects)
        res = evaluate(methods, obj, repeat=args.repeat)
        seqs = [p[0] for p in obj]
        print(table(res, seqs, "small object: 24x24 px square moving 40 px, 192x128"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
