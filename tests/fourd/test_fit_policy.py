"""The two fitting bugs of issue 13, and the density-control mechanics."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from motion4d.fourd import (  # noqa: E402
    DensifyStrategy,
    FitConfig,
    Gaussians,
    densify_ops,
    fit_static,
    static_fit_config,
)
from motion4d.types import Camera  # noqa: E402


def _camera(size=16):
    K = np.array([[size, 0, size / 2], [0, size, size / 2], [0, 0, 1.0]])
    return Camera(K, np.eye(3), np.array([0.0, 0.0, 3.0]), size, size)


def test_sh_rest_rate_is_a_twentieth_through_adam():
    # Adam's first step moves every parameter by ~lr whatever the gradient's scale, so
    # dividing shN's gradient by 20 (the old code) left its step at lr_sh0.
    rng = np.random.default_rng(0)
    g = Gaussians.from_points(rng.uniform(-0.5, 0.5, (40, 3)), sh_degree=1, rng=0)
    g.params["shN"] = torch.tensor(rng.normal(0, 0.2, (40, 3, 3)), dtype=torch.float32)
    before = {k: v.clone() for k, v in g.params.items()}
    img = rng.uniform(0, 1, (1, 16, 16, 3)).astype(np.float32)
    cfg = FitConfig(iters=1, densify=None)
    fit_static(img, [_camera()], g, config=cfg)
    d0 = (g.params["sh0"] - before["sh0"]).abs()
    dn = (g.params["shN"] - before["shN"]).abs()
    moved0, movedn = d0[d0 > 0], dn[dn > 0]
    assert len(moved0) and len(movedn)
    assert moved0.max().item() == pytest.approx(cfg.lr_sh0, rel=0.01)
    assert movedn.max().item() == pytest.approx(cfg.lr_sh0 / 20, rel=0.01)


def test_opacity_reset_fires_within_the_densification_window():
    # The old default (every 3000 steps, only while step < stop = 1500) never fired.
    for strategy in (DensifyStrategy(), static_fit_config(2000).densify):
        steps = [s for s in range(strategy.stop) if strategy.resets_at(s)]
        assert len(steps) >= 2, strategy
        assert all(s < strategy.stop for s in steps)
    assert not any(DensifyStrategy(reset_every=0).resets_at(s) for s in range(5000))


def test_reset_clamps_opacities_and_zeros_adam_moments():
    g = Gaussians.random(([-1, -1, 2], [1, 1, 4]), 30, opacity=0.6, rng=0)
    p = {k: v.requires_grad_(True) for k, v in g.params.items()}
    opt = torch.optim.Adam([{"params": [v], "name": k} for k, v in p.items()], lr=0.01)
    (p["opacities"].sum() + p["means"].sum()).backward()
    opt.step()
    densify_ops.reset_opacity(p, opt, 0.01)
    assert torch.sigmoid(p["opacities"]).max().item() <= 0.01 + 1e-6
    assert opt.state[p["opacities"]]["exp_avg"].abs().max().item() == 0


def test_grow_and_prune_keep_optimizer_consistent():
    g = Gaussians.random(([-1, -1, 2], [1, 1, 4]), 10, rng=0)
    p = {k: v.requires_grad_(True) for k, v in g.params.items()}
    opt = torch.optim.Adam([{"params": [v], "name": k} for k, v in p.items()], lr=0.01)
    p["means"].sum().backward()
    opt.step()
    m_old = opt.state[p["means"]]["exp_avg"].clone()
    scales0 = p["scales"].detach().numpy().copy()
    clone = torch.zeros(10, dtype=torch.bool)
    split = torch.zeros(10, dtype=torch.bool)
    clone[1] = True
    split[2] = True
    densify_ops.grow(p, opt, clone, split)
    assert p["means"].shape[0] == 10 - 1 + 1 + 2
    for pg in opt.param_groups:
        assert pg["params"][0] is p[pg["name"]]
    st = opt.state[p["means"]]["exp_avg"]
    keep = [i for i in range(10) if i != 2]
    np.testing.assert_array_equal(st[:9].numpy(), m_old[keep].numpy())
    np.testing.assert_array_equal(st[9].numpy(), m_old[1].numpy())  # the clone
    assert st[10:].abs().max().item() == 0  # split children start fresh
    parent = np.exp(scales0[2])
    np.testing.assert_allclose(np.exp(p["scales"][10:].detach().numpy()), [parent / 1.6] * 2, 1e-5)
    keep_mask = torch.ones(12, dtype=torch.bool)
    keep_mask[0] = False
    densify_ops.prune(p, opt, keep_mask)
    assert p["opacities"].shape[0] == 11
    assert opt.state[p["means"]]["exp_avg"].shape == (11, 3)


def test_large_gaussians_pruned_only_after_first_reset():
    s = DensifyStrategy(start=0, stop=1000, every=100, reset_every=200)
    g = Gaussians.random(([-1, -1, 2], [1, 1, 4]), 6, opacity=0.5, rng=0)
    p = g.params
    p["scales"][0] = np.log(50.0)  # larger than 0.1 * extent (extent 100)
    state = s.initialize_state(6)
    assert not s.prune_mask(p, state, 100.0, 100).any()
    assert s.prune_mask(p, state, 100.0, 300).nonzero()[:, 0].tolist() == [0]
    state["radius"][3] = 0.5  # filled half the image in some view
    assert s.prune_mask(p, state, 100.0, 300).nonzero()[:, 0].tolist() == [0, 3]


def test_large_prune_measures_far_gaussians_against_their_depth():
    # issue 12: 3DGS's world-size rule (0.1 x extent) deleted the large far Gaussians
    # that cover a distant sky (train PSNR fell 27.8 -> 19.8 dB at the first large-prune)
    s = DensifyStrategy(start=0, stop=1000, every=100, reset_every=200, prune_scale2d=None)
    cam = Camera(np.diag([16.0, 16.0, 1.0]), np.eye(3), np.zeros(3), 16, 16)
    cam.K[:2, 2] = 8.0
    g = Gaussians.from_points(np.array([[0.0, 0.0, 3.0], [0.0, 0.0, 40.0]]), rng=0)
    g.params["scales"][:] = float(np.log(2.0))  # both above 0.1 * extent (extent 10)
    p = {k: v.requires_grad_(True) for k, v in g.params.items()}
    opt = torch.optim.Adam([{"params": [v], "name": k} for k, v in p.items()], lr=0.0)
    state = s.initialize_state(2)
    out = g.render(cam)
    out.projected.means2d.retain_grad()
    out.color.sum().backward()
    assert s.step_post_backward(p, opt, state, out, 50, 10.0) is False  # statistics only
    np.testing.assert_allclose(state["depth"].numpy(), [3.0, 40.0], rtol=1e-5)
    # near: 2 > 0.1 * max(10, 3); far: 2 < 0.1 * 40 (its angular size is small)
    assert s.prune_mask(p, state, 10.0, 300).tolist() == [True, False]
    unseen = s.initialize_state(2)  # never seen: the extent rule of 3DGS
    assert s.prune_mask(p, unseen, 10.0, 300).tolist() == [True, True]


def test_screen_size_prune_spares_the_far_background():
    # issue 12: screen-filling far Gaussians cover a smooth sky; pruning them cost
    # 7.5 dB held out on the 'static' scene (20.6 -> 28.1 dB without, benchmarks/fourd.py)
    s = DensifyStrategy(start=0, stop=1000, every=100, reset_every=200, prune_scale3d=None)
    g = Gaussians.random(([-1, -1, 2], [1, 1, 4]), 3, opacity=0.5, rng=0)
    state = s.initialize_state(3)
    state["radius"][:] = torch.tensor([0.5, 0.5, 0.01])  # two fill half the image
    state["depth"][:] = torch.tensor([3.0, 40.0, 3.0])  # one of them far (extent 10)
    assert s.prune_mask(g.params, state, 10.0, 300).tolist() == [True, False, False]


def test_run_fit_batch_renders_several_views_per_step_and_averages_their_loss():
    from motion4d.fourd.fitting import run_fit
    from motion4d.fourd.losses import photometric_loss

    rng = np.random.default_rng(0)
    g = Gaussians.from_points(rng.uniform(-0.5, 0.5, (30, 3)), opacity=0.5, rng=0)
    p = {k: v.requires_grad_(True) for k, v in g.params.items()}
    cam = _camera()
    targets = [torch.full((16, 16, 3), v) for v in (0.2, 0.8)]
    seen, first = [], []

    def render_view(i):
        seen.append(i)
        out = g.render(cam)
        if not first:
            first.append(float(photometric_loss(out.color.detach(), targets[i], ssim_weight=0.2)))
        return out, targets[i]

    strategy = DensifyStrategy(start=0, stop=10, every=100)  # statistics only
    cfg = FitConfig(iters=3, batch=2, densify=strategy)
    groups = [{"params": [v], "lr": 0.0, "name": k} for k, v in p.items()]
    losses = run_fit(p, groups, 2, render_view, cfg, extent=1.0)
    # two views per step, each view once per epoch; the loss is their mean
    assert len(seen) == 6 and sorted(seen[:2]) == [0, 1]
    assert len(losses) == 3
    with torch.no_grad():
        both = [float(photometric_loss(g.render(cam).color, t, ssim_weight=0.2)) for t in targets]
    assert losses[0] == pytest.approx(np.mean(both), rel=1e-5)
    assert first[0] != pytest.approx(losses[0], rel=1e-3)
    with pytest.raises(ValueError, match="batch"):
        FitConfig(batch=0)
