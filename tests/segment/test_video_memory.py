"""`segment_video` holds a long video in a few bytes per pixel and frame (issue 16).

Memory, not time: tracemalloc's peak of the whole call on a short and a longer clip
of the same synthetic scene; their difference per added frame and working pixel is
what a long video costs. Float32 frames and flows kept for every frame (12 + 8 bytes),
a second copy of the flows, int32 label maps in the graph-cut passes and colour costs
of every layer and frame (4 bytes per layer) came to over 50 bytes; the float16
frames and motion, int16 label maps and per-code colour table keep it near 25.
"""

import tracemalloc

import numpy as np
import pytest

from motion4d.segment.video import segment_video
from motion4d.synth import make_layered_sequence

# bytes per working pixel and frame that the driver may keep for the whole video:
# frames 6 + motion 4 + the passes' label maps and colour codes (2 bytes each), with room
# for the per-frame temporaries; a float32 copy of frames or flows alone exceeds it
BUDGET = 40.0


def _peak_bytes(seq, num_frames: int) -> int:
    frames, flows = seq.frames[:num_frames], seq.flows[: num_frames - 1]
    tracemalloc.start()
    try:
        res = segment_video(frames, flows=flows, num_layers=4)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert res.num_layers >= 2  # the graph-cut passes ran (one layer skips them)
    return peak


@pytest.fixture(scope="module")
def seq():
    return make_layered_sequence(height=60, width=80, num_frames=18, rng=0)


def test_segment_video_memory_per_frame_stays_within_budget(seq):
    segment_video(seq.frames[:3], flows=seq.flows[:2], num_layers=4)  # imports, kernels
    short, long = _peak_bytes(seq, 6), _peak_bytes(seq, 18)
    per_pixel_frame = (long - short) / (12 * 60 * 80)
    assert 0 < per_pixel_frame < BUDGET, per_pixel_frame


def test_segment_video_keeps_float32_outputs(seq):
    res = segment_video(seq.frames[:4], flows=seq.flows[:3], num_layers=4)
    assert res.labels.dtype == np.int32 and res.flows.dtype == np.float32
    # given flows come back at the working size: their values survive half precision
    np.testing.assert_allclose(res.flows, seq.flows[:3], atol=0.02)
