"""`motion4d view`: a local interactive 3D viewer of a 4D model or a point cloud, on viser.

viser (Yi et al., "Viser: imperative, web-based 3D visualization in Python", 2025) serves
its web client from the installed package on localhost, so it needs no network.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["ScenePoints", "launch_viewer", "load_scene_points"]


@dataclass(frozen=True)
class ScenePoints:
    """What the viewer draws.

    Attributes
    ----------
    means : ndarray of shape (T, N, 3)
        Point positions at each time (T = 1 for a static cloud).
    times : ndarray of shape (T,)
    colors : ndarray of shape (N, 3), uint8
    """

    means: np.ndarray
    times: np.ndarray
    colors: np.ndarray


def _ply_colors(path: Path, count: int) -> np.ndarray | None:
    from motion4d.io.ply import read_gaussian_ply

    try:
        ply = read_gaussian_ply(path)
    except ValueError:
        return None
    if ply.means.shape[0] != count:
        return None
    rgb = np.clip(0.5 + 0.28209479177387814 * ply.sh_dc, 0, 1)  # degree-0 SH to colour
    return (rgb * 255).astype(np.uint8)


def load_scene_points(path: str | os.PathLike[str]) -> ScenePoints:
    """Read what `motion4d view` shows from a fit4d output folder or a 3DGS PLY file.

    A folder gives its ``trajectories.npz`` (``means`` (T, N, 3), ``times``), coloured by
    the first PLY of the same Gaussians found beside it; a PLY file gives a static cloud.

    Raises
    ------
    ValueError
        If nothing viewable is found.
    """
    p = Path(path)
    if p.is_file() and p.suffix.lower() == ".ply":
        from motion4d.io.ply import read_gaussian_ply

        ply = read_gaussian_ply(p)
        means = np.asarray(ply.means, np.float64)[None]
        return ScenePoints(means, np.zeros(1), _ply_colors(p, means.shape[1]))
    traj = p / "trajectories.npz"
    if not traj.is_file():
        raise ValueError(
            f"nothing to view in {str(p)!r}: give a fit4d output folder (with "
            "trajectories.npz) or a Gaussian PLY file"
        )
    with (
        open(traj, "rb") as fh,
        np.load(fh, allow_pickle=False) as z,
    ):
        if "means" not in z.files:
            raise ValueError(f"{str(traj)!r} has no 'means' array")
        means = np.asarray(z["means"], np.float64)
        times = np.asarray(z["times"], np.float64) if "times" in z.files else None
    if means.ndim != 3 or means.shape[2] != 3 or not np.isfinite(means).all():
        raise ValueError(f"{str(traj)!r}: 'means' must be finite (T, N, 3); got {means.shape}")
    if times is None or times.shape != (means.shape[0],):
        times = np.linspace(0, 1, means.shape[0])
    colors = None
    for ply in sorted(p.rglob("*.ply")):
        colors = _ply_colors(ply, means.shape[1])
        if colors is not None:
            break
    if colors is None:
        z = means[0, :, 2]
        span = np.ptp(z) or 1.0
        colors = np.stack([(z - z.min()) / span, 0.4 + 0 * z, 1 - (z - z.min()) / span], 1)
        colors = (colors * 255).astype(np.uint8)
    return ScenePoints(means, times, colors)


def launch_viewer(
    path: str | os.PathLike[str],
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    timeout: float | None = None,
    on_ready: Callable[[str], None] | None = None,
) -> None:
    """Serve an interactive 3D view of `path` (see `load_scene_points`) until stopped.

    Parameters
    ----------
    path : path-like
        A fit4d output folder or a PLY file.
    host, port : str, int
        Where to serve (``port=0`` picks a free port).
    timeout : float, optional
        Stop after this many seconds (default: run until Ctrl-C).
    on_ready : callable, optional
        Called with the viewer's URL once it serves.
    """
    import viser

    scene = load_scene_points(path)
    if port == 0:
        import socket

        with socket.socket() as sock:
            sock.bind((host, 0))
            port = sock.getsockname()[1]
    server = viser.ViserServer(host=host, port=port, verbose=False)
    try:
        size = float(np.ptp(scene.means[0], axis=0).max() or 1.0) / 300
        cloud = server.scene.add_point_cloud(
            "/gaussians", scene.means[0].astype(np.float32), scene.colors, point_size=size
        )
        if len(scene.times) > 1:
            slider = server.gui.add_slider(
                "time index", min=0, max=len(scene.times) - 1, step=1, initial_value=0
            )

            @slider.on_update
            def _(_event) -> None:
                cloud.points = scene.means[int(slider.value)].astype(np.float32)

        if on_ready is not None:
            on_ready(f"http://{host}:{server.get_port()}")
        start = time.monotonic()
        while timeout is None or time.monotonic() - start < timeout:
            time.sleep(0.1)
    finally:
        server.stop()
