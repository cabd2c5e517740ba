"""Space-time radiance fields (kplanes) and neural scene flow fields (nsff)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from motion4d.fields import (  # noqa: E402
    NSFF,
    FeaturePlanes,
    KPlanes,
    SceneBox,
    camera_rays,
    composite,
    plane_tv,
    time_smoothness,
)
from motion4d.fourd import MODELS, load_model  # noqa: E402
from motion4d.fourd.data import SceneData  # noqa: E402
from motion4d.fourd.metrics import psnr  # noqa: E402
from motion4d.synth.dynamic_scene import make_dynamic_scene  # noqa: E402

TINY = dict(
    rays=256, n_near=2, n_core=32, n_far=8, resolutions=(32, 64), occ_warmup=50, occ_every=50
)


def _data(sc) -> SceneData:
    return SceneData.from_views(sc.train, name=sc.name)


@pytest.fixture(scope="module")
def tiny():
    sc = make_dynamic_scene("rigid", views=3, frames=3, size=24, test_height=1.6, samples=1)
    return sc, _data(sc)


def test_registered():
    assert MODELS.get("kplanes").function is KPlanes
    assert MODELS.get("nsff").function is NSFF


def test_time_planes_start_static_and_regularisers():
    g = FeaturePlanes((8,), 4, 5)
    x = torch.rand(50, 3) * 2 - 1
    f0 = g(torch.cat([x, -torch.ones(50, 1)], 1))
    f1 = g(torch.cat([x, torch.ones(50, 1)], 1))
    assert torch.allclose(f0, f1)  # time planes are 1: no time dependence yet
    lin = torch.linspace(0, 1, 6).view(1, 1, 6, 1).expand(1, 2, 6, 4).clone()
    assert float(time_smoothness([lin])) < 1e-12  # linear in t: no second difference
    bump = lin.clone()
    bump[:, :, 3] += 1.0
    assert float(time_smoothness([bump])) > 0.1
    assert float(plane_tv([torch.ones(1, 2, 5, 5)])) == 0.0
    assert float(plane_tv([torch.rand(1, 2, 5, 5)])) > 0.0


def test_contraction_and_compositing():
    box = SceneBox((0.0, 0.0, 0.0), 2.0, 0.1, 50.0)
    near = torch.tensor([[1.0, 0.0, 0.0]])
    assert torch.allclose(box.contract(near), near / 4)
    far = torch.tensor([[1e4, -1e4, 3e3]])
    assert float(torch.linalg.vector_norm(box.contract(far))) < 1.0 + 1e-6
    sigma = torch.tensor([[0.0, 5.0, 5.0, 0.0]])
    w, alpha, left = composite(sigma, torch.full((1, 4), 0.2))
    assert torch.allclose(w.sum(1) + left, torch.ones(1), atol=1e-5)
    assert float(w[0, 0]) == 0.0 and float(w[0, 1]) > float(w[0, 2])


def test_rays_have_unit_camera_depth(tiny):
    sc, data = tiny
    cam = data.cameras[0]
    o, d = camera_rays(cam)
    z = d @ torch.as_tensor(cam.R[2], dtype=torch.float32)
    assert torch.allclose(z, torch.ones_like(z), atol=1e-5)
    pts = (o + d * torch.as_tensor(data.depths[0].reshape(-1))[:, None]).numpy()
    cz = pts @ cam.R.T + cam.t
    assert np.allclose(cz[:, 2], data.depths[0].reshape(-1), rtol=1e-4)


@pytest.fixture(scope="module")
def fitted(tiny):
    _, data = tiny
    return KPlanes.fit(data, iters=150, seed=0, **TINY)


def test_kplanes_beats_constant_colour_on_held_out_views(tiny, fitted):
    sc, data = tiny
    mean = data.images.mean(axis=(0, 1, 2))
    gains = []
    with torch.no_grad():
        for fr in sc.test:
            img = fitted.render(fr.camera, fr.time).color.clamp(0, 1).numpy()
            gains.append(psnr(img, fr.image) - psnr(np.broadcast_to(mean, img.shape), fr.image))
    assert np.mean(gains) > 3.0


def test_kplanes_save_load_particles(fitted, tmp_path):
    path = tmp_path / "m.npz"
    fitted.save(path)
    back = load_model(path, "kplanes")
    cam = _cam()
    a = fitted.render(cam, 0.3).color
    b = back.render(cam, 0.3).color
    assert torch.allclose(a, b)
    means, times = back.trajectories()
    assert means.shape[0] == len(times) == 3 and np.isfinite(means).all()
    with pytest.raises(ValueError, match="time"):
        back.render(cam, 1.5)


def _cam():
    return make_dynamic_scene("rigid", views=1, frames=1, size=16, samples=1).train[0].camera


def test_bad_input(tiny):
    _, data = tiny
    with pytest.raises(ValueError, match="unknown kplanes option"):
        KPlanes.fit(data, iters=1, bogus=1)
    one = data.at_time(0.0)
    with pytest.raises(ValueError, match="distinct times"):
        NSFF.fit(one, iters=1)


def test_nsff_rendered_flow_follows_a_known_scene_flow(tiny):
    """A dynamic branch whose scene flow is a constant translation: the rendered 2D flow
    of the opaque content is the projection of that translation."""
    sc, data = tiny
    model = NSFF.fit(data, iters=2, seed=0, extra={"flow_method": "horn-schunck"}, **TINY)
    shift = torch.tensor([0.3, -0.2, 0.1])
    mlp = model.dynamic_field.mlp[-1]
    with torch.no_grad():
        mlp.weight[4:10] = 0.0
        mlp.bias[4:7] = torch.atanh(shift / model.box.radius)
        mlp.bias[7:10] = -torch.atanh(shift / model.box.radius)
        mlp.weight[0] = 0.0
        mlp.bias[0] = 5.0  # dense dynamic content everywhere: it sits at the near plane
    model.static_field.mlp[-1].bias.data[0] = -30.0
    cam = data.cameras[0]
    flow = model.render_flow(cam, 0.0, cam, 0.5)
    r = model.render(cam, 0.0)
    o, d = camera_rays(cam)
    x = (o + d * r.depth.reshape(-1, 1)).numpy().astype(np.float64)
    x2 = x + shift.numpy()
    uv = x2 @ cam.R.T + cam.t
    uv = (uv @ cam.K.T)[:, :2] / (uv @ cam.K.T)[:, 2:]
    ys, xs = np.mgrid[0 : cam.height, 0 : cam.width]
    want = uv - np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], 1)
    got = flow.reshape(-1, 2)
    ok = r.alpha.reshape(-1).numpy() > 0.99
    assert ok.mean() > 0.9
    cos = (got[ok] * want[ok]).sum(1) / (
        np.linalg.norm(got[ok], axis=1) * np.linalg.norm(want[ok], axis=1) + 1e-9
    )
    assert np.median(cos) > 0.99
    back = model.render_flow(cam, 0.5, cam, 0.0)
    assert np.median((back.reshape(-1, 2)[ok] * got[ok]).sum(1)) < 0  # backward flow opposes


@pytest.fixture(scope="module")
def moving():
    """NSFF after 150 steps on two cameras x 9 times of the rigid scene (32 px), and
    the frames of camera 0 that have a ground-truth flow to the next time (1 / 8)."""
    sc = make_dynamic_scene("rigid", views=2, frames=9, size=32, test_height=1.6, samples=1)
    opts = {**TINY, "rays": 128, "n_core": 16}
    model = NSFF.fit(_data(sc), iters=150, seed=0, extra={"flow_method": "horn-schunck"}, **opts)
    return model, [fr for fr in sc.train if fr.flow is not None and fr.view == 0]


def _moving_pixels(fr) -> np.ndarray:
    return np.linalg.norm(fr.flow, axis=-1) > 0.5


@pytest.mark.slow
def test_nsff_dynamic_branch_holds_the_moving_objects(moving):
    """The dynamic branch's share of the rendered density on the moving objects is
    > 0.5 (when the scene-flow losses used the combined rendering the static branch
    took the objects too: a share of a few per cent, and no gradient to the flow)."""
    model, frames = moving
    share = []
    for fr in frames:
        o, d = camera_rays(fr.camera)
        with torch.no_grad():
            r = model.render_rays(o, d, fr.time)
        s = ((r["weights"] * r["share"]).sum(-1) / r["alpha"].clamp_min(1e-6)).numpy()
        share.append(s.reshape(fr.flow.shape[:2])[_moving_pixels(fr)])
    assert np.mean(np.concatenate(share)) > 0.5


@pytest.mark.slow
@pytest.mark.xfail(
    reason="150 steps at 32 px do not learn the scene flow's magnitude: the rendered "
    "flow on the moving objects stays about zero (relative EPE 1.00); the horn-schunck "
    "supervision itself has 1.74 px EPE there against a mean motion of 1.34 px"
)
def test_nsff_learns_the_flow_of_a_moving_object(moving):
    """The rendered 2D flow on the moving objects beats zero flow (relative EPE 1)."""
    model, frames = moving
    rel = []
    for fr in frames:
        mov = _moving_pixels(fr)
        fl = model.render_flow(fr.camera, fr.time, fr.camera, fr.time + 1 / 8)[mov]
        rel.append(
            np.linalg.norm(fl - fr.flow[mov], axis=-1) / np.linalg.norm(fr.flow[mov], axis=-1)
        )
    assert np.mean(np.concatenate(rel)) < 0.8
