"""Writing small synthetic clips for the CLI tests."""

from pathlib import Path

from motion4d.io import write_image


def write_frames(directory: Path, frames) -> Path:
    """Write `frames` as f0.png, f1.png, ... into `directory` (made if missing); return it."""
    directory.mkdir(parents=True, exist_ok=True)
    for t, frame in enumerate(frames):
        write_image(directory / f"f{t}.png", frame)
    return directory
