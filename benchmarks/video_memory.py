"""Peak memory of ``motion4d flow|track|segment VIDEO`` on a long, large video.

Generates a synthetic 1920x1080 H.264 video (a large texture under a slow
pan plus a moving textured disc), runs the CLI on its first N frames for
several N in a child process, and reports the child's peak RSS
(``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss``). Flat peak RSS across N
shows that frames are streamed and outputs written as they come.

Usage: python benchmarks/video_memory.py [--frames 300] [--width 3840 --height 2160]
       [--commands flow,track,segment] [--method fast]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def make_video(path: Path, num_frames: int, width: int, height: int) -> None:
    import cv2

    from motion4d.io import VideoWriter
    from motion4d.synth import make_texture

    tex = (make_texture(height + 400, width + 400, rng=0) * 255).astype(np.uint8)
    disc = (make_texture(300, 300, rng=1) * 255).astype(np.uint8)
    yy, xx = np.mgrid[0:300, 0:300]
    inside = (xx - 150) ** 2 + (yy - 150) ** 2 < 150**2
    with VideoWriter(path, fps=30) as writer:
        for t in range(num_frames):
            m = np.float32([[1, 0, -(50 + 0.7 * t) % 300], [0, 1, -(40 + 0.3 * t) % 300]])
            frame = cv2.warpAffine(tex, m, (width, height), borderMode=cv2.BORDER_REFLECT)
            x0 = int(200 + 3 * t) % (width - 300)
            y0 = int(300 + np.sin(t / 20) * 200)
            frame[y0 : y0 + 300, x0 : x0 + 300][inside] = disc[inside]
            writer.write(frame)


def run_cli(video: Path, command: str, method: str, out: Path) -> tuple[float, float]:
    """Run ``motion4d COMMAND`` in a fresh child; return (its peak RSS in MB, seconds)."""
    probe = (
        "import resource, subprocess, sys\n"
        "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL)\n"
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    )
    target = out / "tracks.npz" if command == "track" else out
    out.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "motion4d.cli", command, str(video), "-o", str(target)]
    if command == "flow":
        cmd += ["-m", method]
    start = time.perf_counter()
    res = subprocess.run(
        [sys.executable, "-c", probe, *cmd], check=True, capture_output=True, text=True
    )
    seconds = time.perf_counter() - start
    shutil.rmtree(out)
    return int(res.stdout.split()[-1]) / 1024.0, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--method", default="fast", help="flow method of the flow command")
    parser.add_argument("--commands", default="flow,track,segment")
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="m4d_mem_"))
    try:
        print(f"{args.width}x{args.height} synthetic H.264 video, `motion4d COMMAND VIDEO -o OUT`")
        print("| command | frames | peak RSS (MB) | seconds | s / frame |")
        print("|---|---|---|---|---|")
        for n in sorted({min(10, args.frames), args.frames}):
            video = work / f"video_{n}.mp4"
            make_video(video, n, args.width, args.height)
            for command in args.commands.split(","):
                peak, secs = run_cli(video, command, args.method, work / f"out_{n}")
                print(f"| {command} | {n} | {peak:.0f} | {secs:.1f} | {secs / n:.2f} |", flush=True)
            video.unlink()
    finally:
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
