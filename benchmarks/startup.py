"""Start-up cost of the CLI: wall time of one command per fresh process.

Usage: python benchmarks/startup.py [--data ../shared/data] [--src src [src ...]]
[--sequences N] [--repeat R]

For every source tree given with ``--src`` (a ``src`` folder, e.g. this checkout's and
one exported from an older commit with ``git archive``), runs in a fresh interpreter:
``motion4d --help``; ``motion4d flow A.png B.png -o x.flo`` on a small synthetic pair
(128 x 96, a textured square moving over a textured background); and
``motion4d segment-tracks FILE_truth.mat -k K`` on the first N Hopkins 155
sequences. Each call runs with a cold numba cache (a fresh ``NUMBA_CACHE_DIR`` per call:
everything it uses compiles) and then warm (a cache filled beforehand); the table gives
the median wall time per call and, for segment-tracks, the median of the seconds the
command itself reports (the segmentation, after imports); "cpu" is the median CPU time
(user + system) of the same calls, which a loaded machine inflates less than wall time.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _pair(folder: Path) -> tuple[Path, Path]:
    import cv2

    rng = np.random.default_rng(0)
    h, w = 96, 128
    base = cv2.GaussianBlur(rng.random((h + 8, w + 8)).astype(np.float32), (0, 0), 1.5)
    obj = cv2.GaussianBlur(rng.random((32, 32)).astype(np.float32), (0, 0), 1.0)
    frames = []
    for t in range(2):
        img = base[t : t + h, t : t + w].copy()
        img[30 + 2 * t : 62 + 2 * t, 40 + 3 * t : 72 + 3 * t] = obj
        frames.append(np.clip(img * 255, 0, 255).astype(np.uint8))
    paths = (folder / "a.png", folder / "b.png")
    for p, f in zip(paths, frames, strict=True):
        cv2.imwrite(str(p), f)
    return paths


def _cpu() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


CPU: list[float] = []  # CPU seconds (user + system) of every call, in order


def _run(cmd: list[str], src: Path, cache: Path) -> tuple[float, str]:
    """Wall time and stdout of one CLI call; `cache` a folder ending in "cold": a fresh one.

    The call's CPU time (user + system, robust to a loaded machine) goes to `CPU`.
    """
    if cache.name == "cold":
        cache = Path(tempfile.mkdtemp(dir=cache.parent))
    env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(cache))
    t0, c0 = time.perf_counter(), _cpu()
    out = subprocess.run(
        [sys.executable, "-m", "motion4d", *cmd], env=env, capture_output=True, text=True
    )
    wall = time.perf_counter() - t0
    CPU.append(_cpu() - c0)
    if out.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed ({out.returncode}): {out.stderr.strip()}")
    return wall, out.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data"))
    parser.add_argument("--src", type=Path, nargs="+", default=[Path("src")])
    parser.add_argument("--sequences", type=int, default=6)
    parser.add_argument("--repeat", type=int, default=3, help="calls per warm measurement")
    parser.add_argument("--skip-flow", action="store_true", help="no flow calls (nan)")
    parser.add_argument(
        "--estimate-k", action="store_true", help="segment-tracks without -k (as a user runs it)"
    )
    args = parser.parse_args()
    hop = sorted((args.data / "hopkins155").glob("*/*_truth.mat"))[: args.sequences]
    motions = {}
    manifest = args.data / "hopkins155" / "MANIFEST.csv"
    if manifest.is_file():
        for line in manifest.read_text().splitlines()[1:]:
            cells = line.split(",")
            motions[cells[0]] = cells[1]
    print(f"{len(hop)} Hopkins sequences; python {sys.version.split()[0]}; {os.cpu_count()} CPUs")
    print(
        "\n| source | numba cache | --help wall / cpu s | flow (128x96 pair) wall / cpu s "
        "| segment-tracks wall / cpu s | segment-tracks reported s |"
    )
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        a, b = _pair(Path(tmp))
        out_flo = str(Path(tmp) / "x.flo")
        for src in args.src:
            warm_cache = Path(tempfile.mkdtemp(dir=tmp))
            if not args.skip_flow:
                _run(["flow", str(a), str(b), "-o", out_flo], src, warm_cache)  # fills the cache
            _run(["segment-tracks", str(hop[0]), "-k", "2"], src, warm_cache)
            for state in ("cold", "warm"):
                cache = Path(tmp) / "cold" if state == "cold" else warm_cache
                reps = 1 if state == "cold" else args.repeat
                helps = [_run(["--help"], src, cache)[0] for _ in range(reps)]
                help_cpu = CPU[-reps:]
                flows = [
                    math.nan
                    if args.skip_flow
                    else _run(["flow", str(a), str(b), "-o", out_flo], src, cache)[0]
                    for _ in range(reps)
                ]
                flow_cpu = [math.nan] * reps if args.skip_flow else CPU[-reps:]
                walls, reported = [], []
                for path in hop:
                    k = [] if args.estimate_k else ["-k", motions.get(path.parent.name, "2")]
                    wall, text = _run(
                        ["segment-tracks", str(path), *k, "--format", "json"], src, cache
                    )
                    walls.append(wall)
                    reported.append(json.loads(text.splitlines()[-1])["seconds"])
                seg_cpu = CPU[-len(hop) :]
                cells = [
                    f"{np.median(x):.2f} / {np.median(c):.2f}"
                    for x, c in ((helps, help_cpu), (flows, flow_cpu), (walls, seg_cpu))
                ]
                print(
                    f"| {src} | {state} | {' | '.join(cells)} | {np.median(reported):.2f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
