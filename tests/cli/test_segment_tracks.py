import json

import numpy as np
import pytest
import scipy.io as sio

import motion4d.cli.segment_tracks  # noqa: F401  (registers the command)
from motion4d.cli import run
from motion4d.segment import METHODS, misclassification_error
from motion4d.synth.trajectories import make_multibody_trajectories


def _save_mat(path, w, labels):
    f2, n = w.shape
    xy = w.reshape(f2 // 2, 2, n).transpose(1, 2, 0)
    x = np.concatenate([xy, np.ones((1, n, f2 // 2))], axis=0)
    sio.savemat(path, {"x": x, "s": (labels + 1)[:, None].astype(np.uint8)})


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("tracks")
    d = make_multibody_trajectories(15, (25, 20), noise=1e-3, rng=0)
    _save_mat(root / "a_truth.mat", d.measurement, d.labels)
    sub = root / "sub"
    sub.mkdir()
    np.savez(sub / "b.npz", points=d.tracks.points, visible=d.tracks.visible)
    return root, d


def _json_lines(capsys):
    out, _ = capsys.readouterr()
    return [json.loads(line) for line in out.strip().splitlines()]


def test_list_methods_default_first(capsys):
    assert run(["segment-tracks", "--list-methods"]) == 0
    out, _ = capsys.readouterr()
    lines = out.strip().splitlines()
    assert [line.split()[0] for line in lines] == list(METHODS)
    assert all(line.endswith(METHODS[line.split()[0]].summary) for line in lines)


def test_directory_json_output(inputs, capsys):
    root, d = inputs
    assert run(["segment-tracks", str(root), "--motions", "2", "--format", "json"]) == 0
    rows = _json_lines(capsys)
    assert [r["input"].rsplit("/", 1)[-1] for r in rows] == ["a_truth.mat", "b.npz"]
    for r in rows:
        assert r["method"] == next(iter(METHODS)) and r["seconds"] >= 0
        assert misclassification_error(d.labels, np.array(r["labels"])) == 0.0


def test_estimated_motions_and_text(inputs, capsys):
    root, _ = inputs
    assert run(["segment-tracks", str(root / "a_truth.mat"), "--method", "ssc"]) == 0
    out, _ = capsys.readouterr()
    assert "2 motions" in out and "ssc" in out


def test_labels_in_file_are_not_used(inputs, tmp_path, capsys):
    _, d = inputs
    _save_mat(tmp_path / "x_truth.mat", d.measurement, np.zeros_like(d.labels))
    assert (
        run(["segment-tracks", str(tmp_path / "x_truth.mat"), "-k", "2", "--format", "json"]) == 0
    )
    (row,) = _json_lines(capsys)
    assert misclassification_error(d.labels, np.array(row["labels"])) == 0.0


@pytest.mark.parametrize(
    ("make", "args", "needle"),
    [
        ("nox", [], "no variable 'x'"),
        ("nan", ["--method", "lsa"], "needs complete"),
        ("ok", ["--motions", "999"], "must not exceed"),
        ("single", [], "at least 2 trajectories"),
        ("ok", ["--method", "magic"], "unknown trajectory segmentation method"),
        ("ok", ["--format", "xml"], "--format"),
    ],
)
def test_bad_input_one_line_exit_2(inputs, tmp_path, capsys, make, args, needle):
    _, d = inputs
    p = tmp_path / "in_truth.mat"
    if make == "nox":
        sio.savemat(p, {"s": np.ones((3, 1))})
    elif make == "nan":
        p = tmp_path / "in.npz"
        pts = d.tracks.points.copy()
        vis = d.tracks.visible.copy()
        vis[0, :5] = False
        pts[~vis] = np.nan
        np.savez(p, points=pts, visible=vis)
    elif make == "single":
        _save_mat(p, d.measurement[:, :1], d.labels[:1])
    else:
        _save_mat(p, d.measurement, d.labels)
    assert run(["segment-tracks", str(p), *args]) == 2
    out, err = capsys.readouterr()
    assert needle in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_missing_input(tmp_path, capsys):
    assert run(["segment-tracks", str(tmp_path / "nope.mat")]) == 2
    assert run(["segment-tracks"]) == 2


def test_one_call_imports_no_scipy_numba_or_dense_modules(inputs):
    """A fresh `segment-tracks` process on a Hopkins file loads only what it uses.

    scipy (0.25-0.45 s of imports), numba and the dense-video segmentation modules are
    what made a one-file call slow (issue 12); this checks that they stay out.
    """
    import subprocess
    import sys

    root, _ = inputs
    code = (
        "import sys\n"
        "from motion4d.cli import run\n"
        f"assert run(['segment-tracks', {str(root / 'a_truth.mat')!r}, '-k', '2']) == 0\n"
        "heavy = ('scipy', 'numba', 'motion4d.segment.graphcut', 'motion4d.segment.video',\n"
        "         'motion4d.geometry')\n"
        "print(sorted(m for m in sys.modules if m.startswith(heavy)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300
    )
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout
