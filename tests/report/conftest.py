from pathlib import Path

import numpy as np
import pytest

from motion4d.io import VideoWriter, write_flo, write_image
from motion4d.track import save_tracks
from motion4d.types import Tracks


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory) -> Path:
    """A run folder with one artifact of every kind the report draws."""
    root = tmp_path_factory.mktemp("run")
    rng = np.random.default_rng(0)
    (root / "flow").mkdir()
    (root / "ground_truth").mkdir()
    for t in range(3):
        gt = np.dstack([np.full((40, 48), 1.0 + t), np.full((40, 48), -0.5)]).astype(np.float32)
        write_flo(root / "ground_truth" / f"flow_{t:05d}.flo", gt)
        write_flo(root / "flow" / f"flow_{t:05d}.flo", gt + 0.25)  # EPE 0.25 sqrt(2)
    # ground truth is looked up beside the run root's ground_truth/: put flows at the root too
    for t in range(3):
        gt = np.dstack([np.full((40, 48), 1.0 + t), np.full((40, 48), -0.5)]).astype(np.float32)
        write_flo(root / f"flow_{t:05d}.flo", gt + 0.5)
    pts = np.cumsum(rng.normal(size=(8, 30, 2)), axis=0).astype(np.float32) + 30
    vis = np.ones((8, 30), bool)
    vis[5:, :10] = False
    pts[~vis] = np.nan
    (root / "tracks").mkdir()
    save_tracks(root / "tracks" / "tracks.npz", Tracks(pts, vis))
    seg = root / "segment"
    seg.mkdir()
    with VideoWriter(seg / "overlay.mp4", fps=5) as writer:
        for t in range(6):
            labels = np.zeros((40, 48), np.uint8)
            labels[10:20, 5 + 3 * t : 15 + 3 * t] = 1
            labels[0:4] = 255
            write_image(seg / f"labels_{t:05d}.png", labels)
            writer.write(np.dstack([labels * 100] * 3).astype(np.uint8))
    fourd = root / "model"
    fourd.mkdir()
    base = rng.normal(size=(200, 3))
    times = np.linspace(0, 1, 5)
    means = np.stack([base + np.array([t, 0.0, 0.0]) for t in times])
    np.savez(fourd / "trajectories.npz", means=means, times=times)
    (root / "bench.md").write_text("| method | EPE |\n|---|---|\n| ours | 0.1 |\n| peer | 0.2 |\n")
    return root
