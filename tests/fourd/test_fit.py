import numpy as np
import pytest

torch = pytest.importorskip("torch")

from motion4d.fourd import (  # noqa: E402
    MODELS,
    DensifyStrategy,
    FitConfig,
    Gaussians,
    StaticModel,
    fit_static,
    load_model,
)
from motion4d.fourd.losses import photometric_loss, ssim  # noqa: E402
from motion4d.fourd.metrics import psnr, ssim_metric  # noqa: E402
from motion4d.geometry.camera import backproject  # noqa: E402
from motion4d.io.ply import read_gaussian_ply, write_gaussian_ply  # noqa: E402
from motion4d.synth.dynamic_scene import make_dynamic_scene  # noqa: E402


def test_metrics_known_values():
    a = np.zeros((16, 16, 3), np.float32)
    b = a + 0.1
    assert psnr(a, b) == pytest.approx(20.0, abs=1e-4)
    assert psnr(a, a) == float("inf")
    assert ssim_metric(b, b) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="target"):
        psnr(a, a[:4])


def test_torch_ssim_matches_skimage():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (24, 20, 3)).astype(np.float32)
    b = np.clip(a + rng.normal(0, 0.1, a.shape), 0, 1).astype(np.float32)
    got = ssim(torch.from_numpy(a).double(), torch.from_numpy(b).double()).item()
    from skimage.metrics import structural_similarity

    want = structural_similarity(
        a,
        b,
        data_range=1.0,
        channel_axis=-1,
        gaussian_weights=True,
        sigma=1.5,
        use_sample_covariance=False,
    )
    # skimage averages over the padded image, ours over valid windows: close, not equal
    assert got == pytest.approx(want, abs=0.05)
    assert photometric_loss(torch.from_numpy(a), torch.from_numpy(a)).item() == pytest.approx(0)


def _static_scene():
    sc = make_dynamic_scene("static", views=4, frames=1, size=20, samples=1, test_views=1)
    rng = np.random.default_rng(0)
    pts, cols = [], []
    for fr in sc.train:
        idx = rng.choice(20 * 20, 60, replace=False)
        uv = np.column_stack([idx % 20 + 0.5, idx // 20 + 0.5])
        pts.append(backproject(fr.camera, uv, fr.depth.ravel()[idx]))
        cols.append(fr.image.reshape(-1, 3)[idx])
    return sc, np.concatenate(pts), np.concatenate(cols)


def test_fit_static_improves_and_densifies():
    sc, pts, cols = _static_scene()
    g = Gaussians.from_points(pts, cols)
    n0 = len(g)
    images = np.stack([f.image for f in sc.train])
    cams = [f.camera for f in sc.train]

    def test_psnr():
        with torch.no_grad():
            return np.mean(
                [psnr(g.render(f.camera).color.clamp(0, 1).numpy(), f.image) for f in sc.test]
            )

    before = test_psnr()
    cfg = FitConfig(
        iters=60,
        densify=DensifyStrategy(start=20, stop=50, every=15, grad_threshold=1e-4, reset_every=0),
    )
    res = fit_static(images, cams, g, config=cfg)
    assert res.gaussians is g
    assert np.mean(res.losses[-10:]) < 0.7 * np.mean(res.losses[:10])
    assert test_psnr() > before + 3.0
    assert len(g) != n0  # densification / pruning changed the set


def test_model_and_ply_round_trip(tmp_path):
    sc, pts, cols = _static_scene()
    g = Gaussians.from_points(pts, cols, sh_degree=1)
    g.params["shN"] = torch.randn_like(g.params["shN"]) * 0.1
    StaticModel(g, {"note": "x"}).save(tmp_path / "m.npz")
    back = load_model(tmp_path / "m.npz")
    assert isinstance(back, StaticModel) and back.meta == {"note": "x"}
    assert MODELS.get("static").function is StaticModel
    for k in g.params:
        np.testing.assert_array_equal(back.gaussians.params[k].numpy(), g.params[k].numpy())
    write_gaussian_ply(tmp_path / "g.ply", g.to_ply())
    g2 = Gaussians.from_ply(read_gaussian_ply(tmp_path / "g.ply"))
    cam = sc.train[0].camera
    with torch.no_grad():
        np.testing.assert_allclose(g2.render(cam).color.numpy(), g.render(cam).color.numpy())


def test_load_model_rejects_other_types_and_nan(tmp_path):
    np.savez(tmp_path / "d.npz", model_type=np.array("dynamic"))
    with pytest.raises(ValueError, match="'dynamic' model"):
        StaticModel.load(tmp_path / "d.npz")
    with pytest.raises(ValueError, match="unknown 4D model 'dynamic'"):
        load_model(tmp_path / "d.npz")
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match="not a motion4d model"):
        load_model(tmp_path / "junk.npz")
    g = Gaussians.random(([-1, -1, -1], [1, 1, 1]), 5, rng=0)
    g.params["means"][2, 1] = float("nan")
    StaticModel(g, {}).save(tmp_path / "nan.npz")
    with pytest.raises(ValueError, match="NaN"):
        load_model(tmp_path / "nan.npz")


def test_random_init_and_bad_inputs():
    g = Gaussians.random(([-1, -1, -1], [1, 1, 1]), 50, rng=0)
    assert len(g) == 50 and (g.params["means"].abs() <= 1).all()
    with pytest.raises(ValueError, match="bounds"):
        Gaussians.random(([1, 1, 1], [0, 0, 0]), 5)
    with pytest.raises(ValueError, match="images"):
        fit_static(np.zeros((2, 4, 4)), [], g)
    with pytest.raises(ValueError, match="iters"):
        FitConfig(iters=0)
