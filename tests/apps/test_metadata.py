import json

import numpy as np
import pytest

from motion4d.apps import (
    DESCRIPTION_SCHEMA,
    describe_segments,
    find_segments,
    read_description,
    validate_description,
    write_description,
)
from motion4d.apps.metadata_io import description_to_dict
from motion4d.synth import Layer, make_layered_sequence

VELOCITIES = {1: (2.0, 0.0), 2: (-1.5, 1.0)}


@pytest.fixture(scope="module")
def described():
    layers = [
        Layer("full", (40, 30), (10, 10), (0.0, 0.0), texture_seed=1),
        Layer("rectangle", (20, 30), (10, 8), VELOCITIES[1], texture_seed=2),
        Layer("ellipse", (60, 25), (9, 9), VELOCITIES[2], texture_seed=3),
    ]
    seq = make_layered_sequence(height=60, width=80, num_frames=6, layers=layers, rng=1)
    frames = [(f * 255 + 0.5).astype(np.uint8) for f in seq.frames]
    desc = describe_segments(frames, labels=list(seq.masks), window=4, flow_method="lucas-kanade")
    return seq, desc


def test_parametric_motion_and_trajectory_follow_the_layers(described):
    seq, desc = described
    assert [s.id for s in desc.segments] == [0, 1, 2]
    assert desc.segments[0].background and not desc.segments[1].background
    for seg in desc.segments[1:]:
        np.testing.assert_allclose(seg.velocity(0, 5), VELOCITIES[seg.id], atol=0.3)
        assert seg.frames == tuple(range(6))
        # centroid moves with the layer
        c = np.array(seg.centroids)
        np.testing.assert_allclose((c[-1] - c[0]) / 5, VELOCITIES[seg.id], atol=0.35)
        ys, xs = np.nonzero(seq.masks[0] == seg.id)
        np.testing.assert_allclose(seg.boxes[0], (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1))
    np.testing.assert_allclose(desc.segments[0].velocity(0, 5), (0.0, 0.0), atol=0.2)
    assert desc.segments[1].dominant_direction == 0  # +x
    assert desc.segments[2].dominant_direction == 5  # 214 degrees: the 225-degree sector
    assert all(iv.perspective is not None for iv in desc.segments[1].motion)


def test_queries(described):
    _, desc = described
    assert [s.id for s in find_segments(desc, direction="left", min_speed=1.0)] == [2]
    assert [s.id for s in find_segments(desc, direction="right", min_speed=1.0)] == [1]
    assert find_segments(desc, direction="right", min_speed=3.0) == []
    assert find_segments(desc, direction="up", min_speed=0.5) == []
    assert [s.id for s in find_segments(desc, direction=213.7, min_speed=1.0, start=2, end=4)] == [
        2
    ]
    with pytest.raises(ValueError, match="unknown direction"):
        find_segments(desc, direction="lefт")


@pytest.mark.parametrize("suffix", [".json", ".xml"])
def test_validated_round_trip(described, tmp_path, suffix):
    _, desc = described
    path = write_description(desc, tmp_path / f"d{suffix}")
    assert read_description(path) == desc
    if suffix == ".xml":
        text = path.read_text()
        for tag in (
            "<Mpeg7",
            "<MovingRegion",
            'motionModel="affine"',
            "<MotionTrajectory",
            "<KeyTimePoint>",
            "<MotionActivity>",
            "<Intensity>",
        ):
            assert tag in text


def test_schema_rejects_broken_descriptions(described, tmp_path):
    _, desc = described
    data = description_to_dict(desc)
    validate_description(data)
    bad = json.loads(json.dumps(data))
    bad["segments"][0]["MotionActivity"]["intensity"] = 9
    with pytest.raises(ValueError, match="intensity"):
        validate_description(bad)
    bad = json.loads(json.dumps(data))
    del bad["segments"][1]["ParametricMotion"][0]["affine"]
    with pytest.raises(ValueError, match="affine"):
        validate_description(bad)
    other = dict(data, version=99)
    (tmp_path / "v.json").write_text(json.dumps(other))
    with pytest.raises(ValueError, match="version"):
        read_description(tmp_path / "v.json")
    assert DESCRIPTION_SCHEMA["properties"]["version"]["const"] == 1
    (tmp_path / "x.xml").write_text("<Mpeg7><oops/></Mpeg7>")
    with pytest.raises(ValueError):
        read_description(tmp_path / "x.xml")


def test_bad_input(tmp_path):
    frame = np.zeros((20, 30, 3), np.uint8)
    with pytest.raises(ValueError, match="at least 2"):
        describe_segments([frame])
    with pytest.raises(ValueError, match="label map"):
        describe_segments([frame, frame], labels=[np.zeros((20, 31), int)] * 2)
    with pytest.raises(ValueError, match="labels end"):
        describe_segments([frame, frame], labels=[np.zeros((20, 30), int)])
