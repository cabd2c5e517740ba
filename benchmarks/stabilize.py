"""Video stabilization: motion4d (Gaussian and L1-optimal paths) against the usual tools.

Peers, in the same run on the same clips: ffmpeg's ``deshake`` filter through PyAV's
``av.filter.Graph``, OpenCV's trajectory-smoothing recipe (goodFeaturesToTrack + LK +
estimateAffinePartial2D + moving average of the trajectory, radius 50, 4 % zoom to hide
borders), vidgear's ``Stabilizer`` (defaults; flushed by repeating the last frame, since it
lags 25 frames and would otherwise drop the end of the clip; in this environment or in the
side environment given by ``--vidgear-python``) and ``vidstab`` (run in a side environment
with ``opencv-contrib-python-headless<5``, given by ``--vidstab-python``). A peer that
cannot run is reported as not run. Every output is scored by
`motion4d.apps.evaluate_stabilization` (definitions in its module docstring).

Also measured: motion4d's smoothing + warping speed given the motion (frames in memory,
640 x 480 synthetic video, known inter-frame motions), and the frames it holds.

Usage: ``python benchmarks/stabilize.py --data ../shared/data [--frames N] [--clips a,b]
[--no-speed]``
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from motion4d.apps import Stabilizer, evaluate_stabilization, stabilize_video
from motion4d.io import VideoReader, VideoWriter
from motion4d.synth import make_shaky_video


def run_deshake(src: Path, dst: Path) -> int:
    import av

    count = 0
    with av.open(str(src)) as container, VideoWriter(dst, fps=VideoReader(src).fps) as writer:
        stream = container.streams.video[0]
        graph = av.filter.Graph()
        buf = graph.add_buffer(template=stream)
        deshake = graph.add("deshake")
        sink = graph.add("buffersink")
        buf.link_to(deshake)
        deshake.link_to(sink)
        graph.configure()

        def drain():
            nonlocal count
            while True:
                try:
                    out = sink.pull()
                except (av.error.BlockingIOError, av.error.EOFError):
                    return
                writer.write(out.to_ndarray(format="rgb24"))
                count += 1

        for frame in container.decode(stream):
            buf.push(frame)
            drain()
        buf.push(None)
        drain()
    return count


def run_opencv_recipe(src: Path, dst: Path, radius: int = 50) -> int:
    import cv2

    frames = list(VideoReader(src))
    transforms = np.zeros((len(frames) - 1, 3))
    prev = cv2.cvtColor(frames[0], cv2.COLOR_RGB2GRAY)
    for i in range(len(frames) - 1):
        cur = cv2.cvtColor(frames[i + 1], cv2.COLOR_RGB2GRAY)
        pts = cv2.goodFeaturesToTrack(prev, maxCorners=200, qualityLevel=0.01, minDistance=30)
        nxt, status, _ = cv2.calcOpticalFlowPyrLK(prev, cur, pts, None)
        ok = status.ravel() == 1
        m, _ = cv2.estimateAffinePartial2D(pts[ok], nxt[ok])
        if m is None:
            m = np.eye(2, 3)
        transforms[i] = (m[0, 2], m[1, 2], np.arctan2(m[1, 0], m[0, 0]))
        prev = cur
    trajectory = np.cumsum(transforms, axis=0)
    kernel = np.ones(2 * radius + 1) / (2 * radius + 1)
    padded = np.pad(trajectory, ((radius, radius), (0, 0)), mode="edge")
    smooth = np.stack(
        [np.convolve(padded[:, k], kernel, mode="same")[radius:-radius] for k in range(3)], 1
    )
    corrected = transforms + (smooth - trajectory)
    h, w = frames[0].shape[:2]
    with VideoWriter(dst, fps=VideoReader(src).fps) as writer:
        writer.write(frames[0])
        for i in range(len(frames) - 1):
            dx, dy, da = corrected[i]
            m = np.array([[np.cos(da), -np.sin(da), dx], [np.sin(da), np.cos(da), dy]])
            out = cv2.warpAffine(frames[i], m, (w, h))
            zoom = cv2.getRotationMatrix2D((w / 2, h / 2), 0, 1.04)
            writer.write(cv2.warpAffine(out, zoom, (w, h)))
    return len(frames)


# vidgear's Stabilizer (defaults) on the clip's frames, read and written in the same
# environment as vidgear (OpenCV < 5 in a side environment when the project's has none):
# it lags `radius` frames and has no flush, so the last frame is pushed `radius` more times
# (a camera at rest after the clip) and the outputs beyond the input's length are dropped.
# Frames go out as one raw uint8 array (N, H, W, 3), RGB, so no second lossy encoding.
VIDGEAR_SCRIPT = """
import sys
import cv2
import numpy as np
from vidgear.gears.stabilizer import Stabilizer

src, dst, radius = sys.argv[1], sys.argv[2], int(sys.argv[3])
cap = cv2.VideoCapture(src)
frames = []
while True:
    ok, frame = cap.read()
    if not ok:
        break
    frames.append(frame)
stab = Stabilizer(smoothing_radius=radius)
out = []
for frame in frames + [frames[-1]] * radius:
    res = stab.stabilize(frame)
    if res is not None and len(out) < len(frames):
        out.append(cv2.cvtColor(res, cv2.COLOR_BGR2RGB))
stab.clean()
np.save(dst, np.stack(out))
"""


def run_vidgear(src: Path, dst: Path, python: str | None, radius: int = 25) -> int:
    """Run the vidgear Stabilizer (defaults, flushed) in `python`, written to `dst`."""
    if not python or not Path(python).exists():
        raise RuntimeError("no environment with vidgear (--vidgear-python)")
    raw = dst.with_suffix(".npy")
    subprocess.run(
        [python, "-c", VIDGEAR_SCRIPT, str(src), str(raw), str(radius)],
        check=True,
        capture_output=True,
        timeout=1800,
    )
    frames = np.load(raw, mmap_mode="r")
    with VideoWriter(dst, fps=VideoReader(src).fps) as writer:
        for frame in frames:
            writer.write(np.ascontiguousarray(frame))
    raw.unlink()
    return len(frames)


# vidstab ends with cv2.destroyAllWindows(), which headless OpenCV builds do not have
VIDSTAB_SCRIPT = """
import sys
import cv2
cv2.destroyAllWindows = lambda: None
from vidstab import VidStab
VidStab().stabilize(input_path=sys.argv[1], output_path=sys.argv[2], border_type="black")
"""


def run_vidstab(src: Path, dst: Path, python: str | None) -> int:
    if not python or not Path(python).exists():
        raise RuntimeError("no side environment with vidstab (--vidstab-python)")
    out = dst.with_suffix(".avi")
    subprocess.run(
        [python, "-c", VIDSTAB_SCRIPT, str(src), str(out)],
        check=True,
        capture_output=True,
        timeout=1800,
    )
    return sum(1 for _ in VideoReader(out))


def clip(src: Path, dst: Path, frames: int | None) -> Path:
    if frames is None:
        return src
    reader = VideoReader(src)
    with VideoWriter(dst, fps=reader.fps, crf=12) as writer:
        for i, frame in enumerate(reader):
            if i >= frames:
                break
            writer.write(frame)
    return dst


def speed_given_motion(num_frames: int = 90) -> dict[str, tuple[float, float]]:
    """Frames per second of wall time and of process CPU time, motions given."""
    video = make_shaky_video(height=480, width=640, num_frames=num_frames, rng=1)
    frames = list(video)
    motions = video.motions
    rates = {}
    for smoothing in ("l1", "gaussian"):
        stab = Stabilizer(smoothing=smoothing)
        t0, c0 = time.perf_counter(), time.process_time()
        n = 0
        for f, m in zip(frames, motions, strict=True):
            n += len(stab.push(f, m))
        n += len(stab.flush())
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        rates[smoothing] = (n / wall, n / cpu, stab.max_buffered)
    return rates


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/data"))
    ap.add_argument("--frames", type=int, default=None, help="first N frames of each clip")
    ap.add_argument("--vidstab-python", default="/tmp/vidstab_venv/bin/python")
    ap.add_argument(
        "--vidgear-python",
        default=sys.executable,
        help="Python of an environment with vidgear (this one by default)",
    )
    ap.add_argument("--stride", type=int, default=3)
    ap.add_argument(
        "--clips", default="synthetic,shaky_walk.mp4,realshort.mp4", help="comma-separated"
    )
    ap.add_argument("--no-speed", action="store_true", help="skip the speed-given-motion run")
    ap.add_argument("--only", default="", help="run only the methods whose name contains this")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="m4d_stab_"))
    synth = tmp / "synthetic.mp4"
    video = make_shaky_video(height=240, width=320, num_frames=120, rng=3)
    with VideoWriter(synth, fps=30, crf=12) as writer:
        for f in video:
            writer.write(f)
    wanted = args.clips.split(",")
    clips = {"synthetic (320x240, 120 f)": synth} if "synthetic" in wanted else {}
    for name in ("shaky_walk.mp4", "realshort.mp4"):
        path = args.data / "videos" / name
        if path.is_file() and name in wanted:
            clips[name] = clip(path, tmp / f"clip_{name}", args.frames)

    def ideal(s, d):
        # the same scene rendered along its smooth (jitter-free) path: a perfect output
        smooth = dataclasses.replace(video, cameras=video.smooth_cameras)
        with VideoWriter(d, fps=30, crf=12) as writer:
            for f in smooth:
                writer.write(f)
        return smooth.num_frames

    peers = {
        "input (no stabilization)": None,
        "ideal (jitter-free render, synthetic only)": ideal,
        "motion4d gaussian affine, fill (default)": lambda s, d: stabilize_video(s, d),
        "motion4d gaussian similarity, fill": lambda s, d: stabilize_video(
            s, d, model="similarity"
        ),
        "motion4d l1 similarity, fill (default before)": lambda s, d: stabilize_video(
            s, d, smoothing="l1", model="similarity"
        ),
        "motion4d l1 affine, fill": lambda s, d: stabilize_video(s, d, smoothing="l1"),
        "motion4d l1 similarity, crop 0.9": lambda s, d: stabilize_video(
            s, d, smoothing="l1", model="similarity", border="crop", crop_ratio=0.9
        ),
        "ffmpeg deshake (PyAV)": run_deshake,
        "OpenCV recipe (r=50)": run_opencv_recipe,
        "vidgear Stabilizer": lambda s, d: run_vidgear(s, d, args.vidgear_python),
        "vidstab (opencv<5 venv)": lambda s, d: run_vidstab(s, d, args.vidstab_python),
    }
    print(
        "| clip | method | stability (min) | translation | rotation | accel. px/f^2 "
        "| accel. deg/f^2 | cropping scale | cropping area | distortion | ITF PSNR dB | fps |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for clip_name, src in clips.items():
        n_in = sum(1 for _ in VideoReader(src))
        for peer, fn in peers.items():
            if (fn is ideal and src != synth) or args.only not in peer:
                continue
            dst = tmp / f"{abs(hash((clip_name, peer)))}.mp4"
            try:
                t0 = time.perf_counter()
                if fn is None:
                    dst, n_out = src, n_in
                else:
                    n_out = fn(src, dst)
                    if not dst.exists() and dst.with_suffix(".avi").exists():
                        dst = dst.with_suffix(".avi")
                fps = n_out / (time.perf_counter() - t0) if fn is not None else float("nan")
                m = evaluate_stabilization(
                    src, dst, stride=args.stride, num_frames=min(n_in, n_out)
                )
            except Exception as err:  # a peer that cannot run is reported, not fatal
                print(
                    f"| {clip_name} | {peer} | not run: {type(err).__name__}: "
                    f"{str(err).splitlines()[0][:80]} | | | | | | | | | |"
                )
                continue
            print(
                f"| {clip_name} | {peer} | {m.stability:.3f} | {m.stability_translation:.3f} "
                f"| {m.stability_rotation:.3f} | {m.acceleration_translation:.2f} "
                f"| {m.acceleration_rotation:.3f} | {m.cropping_scale:.3f} | {m.cropping_area:.3f} "
                f"| {m.distortion:.3f} | {m.itf_psnr:.2f} | {fps:.1f} |",
                flush=True,
            )
    if args.no_speed:
        return
    rates = speed_given_motion()
    print()
    for name, (wall, cpu, held) in rates.items():
        print(
            f"smoothing + warping given the motion, 640x480, 90 frames in memory, {name}: "
            f"{wall:.1f} fps wall, {cpu:.1f} fps of process CPU time; {held} frames held"
        )
    sys.stdout.flush()


if __name__ == "__main__":
    main()
