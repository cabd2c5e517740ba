"""See a run's results: a self-contained HTML report and a local 3D viewer."""

from motion4d.report.page import SECTIONS, build_report
from motion4d.report.viewer import launch_viewer, load_scene_points

__all__ = ["SECTIONS", "build_report", "launch_viewer", "load_scene_points"]
