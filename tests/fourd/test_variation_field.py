"""Gaussian variation fields (``gvf``): reconstruction, PCA baseline, files, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from motion4d.fourd import (  # noqa: E402
    DynamicGaussians,
    Gaussians,
    GaussianVariationField,
    GVFConfig,
    StaticModel,
    VariationCurves,
    encode_variations,
    load_model,
    model_type_of,
    pca_variations,
    variation_curves,
)
from motion4d.fourd.variation_curves import gaussians_from_variations  # noqa: E402
from motion4d.fourd.variation_field import VariationDecoder  # noqa: E402
from motion4d.geometry.rotations import matrix_to_quat, quat_multiply  # noqa: E402


def two_part_model(n=600, times=5, seed=0) -> DynamicGaussians:
    """Known smooth motion: x < 0 turns about z (up to 0.5 rad), x >= 0 translates."""
    rng = np.random.default_rng(seed)
    base = Gaussians.random(([-1, -1, -1], [1, 1, 1]), n, opacity=0.5, rng=rng)
    x0 = base.params["means"].detach().numpy().astype(np.float64)
    q0 = base.params["quats"].detach().numpy().astype(np.float64)
    q0 /= np.linalg.norm(q0, axis=1, keepdims=True)
    left = x0[:, 0] < 0
    means, quats = [], []
    for t in np.linspace(0, 1, times):
        a = 0.5 * t
        rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        m = x0.copy()
        m[left] = x0[left] @ rot.T
        m[~left] += [0.3 * t, 0.1 * np.sin(3 * t), 0.0]
        q = q0.copy()
        q[left] = quat_multiply(matrix_to_quat(rot[None])[0], q0[left])
        means.append(m)
        quats.append(q)
    f = lambda a: torch.tensor(np.stack(a), dtype=torch.float32)  # noqa: E731
    return DynamicGaussians(base, f(means), f(quats), {"background": [0.0, 0.0, 0.0]})


@pytest.fixture(scope="module")
def model():
    return two_part_model()


@pytest.fixture(scope="module")
def gvf(model):
    return GaussianVariationField.from_model(model, GVFConfig(iters=300, num_latents=16))


def test_curves_hold_the_known_variations(model):
    c = variation_curves(model)
    assert c.attributes == ("means", "quats") and c.deltas.shape == (4, 600, 7)
    expect = (model.track_means[1:] - model.track_means[0]).numpy()
    np.testing.assert_allclose(c.deltas[..., :3], expect, atol=1e-6)
    assert c.raw_floats == 4 * 600 * 7


def test_untrained_decoder_is_the_static_canonical_model():
    dec = VariationDecoder(7, GVFConfig())
    with torch.no_grad():
        out = dec(torch.randn(3, 32, 8), torch.rand(50, 3) * 2 - 1)
    assert out.shape == (3, 50, 7) and float(out.abs().max()) == 0.0


def test_gvf_reconstructs_smooth_motion_and_renders_it(model, gvf):
    c = variation_curves(model)
    d = gvf.decode()
    rms = float(np.sqrt(np.mean(np.sum(c.deltas[..., :3] ** 2, -1))))
    err = np.linalg.norm(d[..., :3] - c.deltas[..., :3], axis=-1)
    # the motion is discontinuous only at the plane x = 0 between the two parts
    assert np.median(err) < 0.06 * rms, (np.median(err), rms)
    assert np.mean(err) < 0.12 * rms
    # the decoded model at the last time sits where the true one does
    g = gvf.gaussians_at(1.0)
    true_last = model.track_means[-1].numpy()
    rms_last = float(np.sqrt(np.mean(np.sum(c.deltas[-1, :, :3] ** 2, -1))))
    last = np.linalg.norm(g.params["means"].numpy() - true_last, axis=1)
    assert np.median(last) < 0.08 * rms_last, (np.median(last), rms_last)
    # the motion code is a fixed size, smaller than the raw per-time attributes
    assert gvf.stored_floats < c.raw_floats


def test_pca_is_exact_on_low_rank_variations_and_counts_its_floats():
    rng = np.random.default_rng(1)
    n, t, d = 300, 4, 3
    coeff = rng.normal(size=(n, 2))
    basis = rng.normal(size=(2, t * d))
    deltas = (coeff @ basis + rng.normal(size=t * d)).reshape(n, t, d).transpose(1, 0, 2)
    base = Gaussians.random(([-1, -1, -1], [1, 1, 1]), n, rng=rng)
    times = np.linspace(0, 1, t + 1)
    c = VariationCurves(base, times, deltas.astype(np.float32), ("means",))
    rec, floats = pca_variations(c, 2)
    np.testing.assert_allclose(rec, c.deltas, atol=1e-4)
    assert floats == n * 2 + 2 * t * d + t * d
    rec1, _ = pca_variations(c, 1)
    assert np.abs(rec1 - c.deltas).max() > 1e-2


def test_save_load_round_trip(gvf, tmp_path):
    path = tmp_path / "m.npz"
    gvf.save(path)
    assert model_type_of(path) == "gvf"
    with np.load(path, allow_pickle=False) as z:
        assert "latents" in z.files and any(k.startswith("decoder.") for k in z.files)
    back = load_model(path, "gvf")
    np.testing.assert_allclose(back.decode(), gvf.decode(), atol=1e-6)
    assert back.stored_floats == gvf.stored_floats
    from motion4d.types import Camera

    cam = Camera(np.array([[20.0, 0, 8], [0, 20, 8], [0, 0, 1]]), np.eye(3), [0, 0, 4.0], 16, 16)
    with torch.no_grad():
        a = gvf.render(cam, 0.6).color
        b = back.render(cam, 0.6).color
    np.testing.assert_allclose(a.numpy(), b.numpy(), atol=1e-6)


def test_bad_input_raises_value_error(model):
    c = variation_curves(model)
    bad = c.deltas.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        encode_variations(VariationCurves(c.canonical, c.times, bad, c.attributes))
    with pytest.raises(ValueError, match="shape"):
        encode_variations(VariationCurves(c.canonical, c.times, c.deltas[..., :5], c.attributes))
    with pytest.raises(ValueError, match="times"):
        encode_variations(VariationCurves(c.canonical, c.times[:3], c.deltas, c.attributes))
    with pytest.raises(ValueError, match="zero"):
        encode_variations(VariationCurves(c.canonical, c.times, 0 * c.deltas, c.attributes))
    static = StaticModel(model.base, {"times": [0.0, 1.0]})
    with pytest.raises(ValueError, match="variation"):
        variation_curves(static)
    frozen = DynamicGaussians(model.base, model.track_means[:1].repeat(3, 1, 1),
                              model.track_quats[:1].repeat(3, 1, 1))  # fmt: skip
    with pytest.raises(ValueError, match="does not vary"):
        variation_curves(frozen)
    with pytest.raises(ValueError, match="heads"):
        GVFConfig(width=30, heads=4)


def test_export4d_gvf_cli(model, tmp_path):
    from motion4d.cli.app import run

    src = tmp_path / "model.npz"
    model.save(src)
    out = tmp_path / "m.gvf.npz"
    args = ["export4d", str(src), "-o", str(out), "--format", "gvf", "--gvf-iters", "20"]
    assert run([*args, "--latents", "8"]) == 0
    back = load_model(out)
    assert back.model_type == "gvf" and back.latents.shape == (4, 8, 8)
    # render4d renders from the gvf file
    frames = [{"file_path": "./r_0", "time": 0.5, "transform_matrix": np.eye(4).tolist()}]
    frames[0]["transform_matrix"][2][3] = 4.0
    tf = tmp_path / "transforms_test.json"
    tf.write_text(json.dumps({"camera_angle_x": 0.8, "w": 16, "h": 16, "frames": frames}))
    assert run(["render4d", str(out), "--transforms", str(tf), "-o", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "r_0.png").is_file()
    # bad input: exit 2, nothing written
    static = tmp_path / "static.npz"
    StaticModel(model.base, {"times": [0.0, 1.0]}).save(static)
    assert run(["export4d", str(static), "-o", str(tmp_path / "s.npz"), "--format", "gvf"]) == 2
    z = tmp_path / "z.npz"
    assert run(["export4d", str(src), "-o", str(z), "--format", "gvf", "--latents", "0"]) == 2
    assert not (tmp_path / "s.npz").exists() and not z.exists()


def test_image_loss_refinement_lowers_the_render_error(model, gvf):
    """The paper's image-level loss: refining on renders of the true motion brings the
    decoded model's renders closer to them."""
    import copy

    from motion4d.fourd import SceneData
    from motion4d.types import Camera

    k = np.array([[20.0, 0, 8], [0, 20, 8], [0, 0, 1]])
    cams = [Camera(k, np.eye(3), [0, 0, 4.0], 16, 16), Camera(k, np.eye(3), [0.5, 0, 4.0], 16, 16)]
    images, cameras, times, views = [], [], [], []
    with torch.no_grad():
        for t in model.times:
            for v, cam in enumerate(cams):
                images.append(model.render(cam, float(t)).color.clamp(0, 1).numpy())
                cameras.append(cam)
                times.append(float(t))
                views.append(v)
    scene = SceneData(np.stack(images), tuple(cameras), np.array(times), views=np.array(views))

    def error(m):
        with torch.no_grad():
            return np.mean(
                [
                    np.abs(m.render(c, t).color.numpy() - im).mean()
                    for im, c, t in zip(images, cameras, times, strict=True)
                ]
            )

    refined = copy.deepcopy(gvf).refine(scene, variation_curves(model), iters=40)
    assert error(refined) < error(gvf)
    with pytest.raises(ValueError, match="no images"):
        gvf.refine(scene.at_time(0.0), iters=1)


def test_gauss4d_slices_give_opacity_variations():
    """gauss4d: the slices at the training times; axis-aligned 4D Gaussians do not move
    but fade in and out (the temporal marginal), so opacities are the variation."""
    from motion4d.fourd import Gauss4D

    rng = np.random.default_rng(2)
    pts = rng.uniform(-1, 1, (80, 3))
    m = Gauss4D.from_points(pts, rng.uniform(0, 1, 80), rng.uniform(0, 1, (80, 3)),
                            time_scale=0.2, meta={"times": [0.0, 0.5, 1.0]})  # fmt: skip
    c = variation_curves(m)
    assert "opacities" in c.attributes and c.deltas.shape[:2] == (2, 80)
    np.testing.assert_allclose(c.deltas[..., :3], 0.0, atol=1e-5)
    g = gaussians_from_variations(c.canonical, c.times, c.attributes, c.deltas, 1.0)
    np.testing.assert_allclose(
        torch.sigmoid(g.params["opacities"]).numpy(),
        torch.sigmoid(m.gaussians_at(1.0).params["opacities"]).numpy(),
        atol=1e-5,
    )
