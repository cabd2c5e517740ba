import threading
import time
import urllib.request

import pytest

from motion4d.cli import run
from motion4d.report import launch_viewer, load_scene_points

pytest.importorskip("viser")


def test_load_scene_points(run_dir, tmp_path):
    scene = load_scene_points(run_dir / "model")
    assert scene.means.shape == (5, 200, 3) and scene.colors.shape == (200, 3)
    with pytest.raises(ValueError, match="nothing to view"):
        load_scene_points(tmp_path)


def test_viewer_serves_locally_and_stops(run_dir):
    urls = []
    thread = threading.Thread(
        target=launch_viewer,
        args=(run_dir / "model",),
        kwargs={"port": 0, "timeout": 6.0, "on_ready": urls.append},
        daemon=True,
    )
    thread.start()
    deadline = time.monotonic() + 30
    while not urls and time.monotonic() < deadline:
        time.sleep(0.05)
    assert urls, "the viewer never became ready"
    with urllib.request.urlopen(urls[0], timeout=10) as resp:
        assert resp.status == 200
        assert b"<html" in resp.read(4096).lower()
    thread.join(timeout=30)
    assert not thread.is_alive(), "the viewer did not stop at its timeout"


def test_view_command_errors(tmp_path, capsys):
    assert run(["view", str(tmp_path)]) == 2
    assert "nothing to view" in capsys.readouterr().err
