"""`run_sfm` on a real handheld clip (../shared/data/videos; skipped when absent)."""

import numpy as np
import pytest

pytest.importorskip("pycolmap")

from motion4d.sfm.pipeline import run_sfm


def test_handheld_clip_registers_every_keyframe_in_one_model(shared_data, tmp_path):
    # realshort.mp4: 36 frames at 320x240, a handheld camera swaying over a static scene
    clip = shared_data / "videos" / "realshort.mp4"
    if not clip.is_file():
        pytest.skip("realshort.mp4 not available")
    run = run_sfm(clip, tmp_path)
    res = run.result
    keys = run.selection.indices
    assert keys.size >= 4 and keys[-1] >= 24  # spread over the clip, not its start
    assert res and res.num_registered == keys.size
    assert len(res.points) >= 40  # the old selection + mapper settings gave 36
    assert res.reprojection_rmse < 1.0
    centres = np.array([-c.R.T @ c.t for c in res.cameras.values()])
    assert np.isfinite(centres).all() and np.ptp(centres, axis=0).max() > 0
