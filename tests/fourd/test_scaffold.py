"""Parts of the motion scaffold (MoSca): node groups, selection, completion, moving tracks."""

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from motion4d.fourd.data import SceneData  # noqa: E402
from motion4d.fourd.scaffold import (  # noqa: E402
    MotionScaffold,
    curve_distance_edges,
    moving_tracks,
    select_nodes,
)
from motion4d.geometry.camera import intrinsics_from_fov, look_at  # noqa: E402
from motion4d.types import Camera  # noqa: E402


def _translating(num=12, times=5, shift=(0.5, 0.0, 0.0), seed=0):
    rng = np.random.default_rng(seed)
    base = rng.uniform(-1, 1, (num, 3))
    steps = np.linspace(0, 1, times)[:, None, None] * np.asarray(shift)
    return base[None] + steps  # (T, num, 3)


def test_edges_stay_inside_groups_and_small_groups_repeat_the_node():
    moving = _translating(8)
    still = _translating(3, shift=(0, 0, 0), seed=1) + 0.05  # close to the moving ones
    traj = np.concatenate([moving, still], axis=1)
    groups = np.array([1] * 8 + [0] * 3)
    nb = curve_distance_edges(traj, 4, groups)
    assert (groups[nb] == groups[:, None]).all()
    # the static group has 3 nodes: 2 neighbours each, the missing slots are the node
    for n in range(8, 11):
        assert sorted(set(nb[n]) - {n}) == sorted({8, 9, 10} - {n})
        assert (nb[n, 2:] == n).all()
    # without groups a static node's nearest nodes may be moving ones
    assert (groups[curve_distance_edges(traj, 4)] != groups[:, None]).any()


def test_select_nodes_spreads_by_curve_distance_and_prefers_the_most_seen():
    # two tracks a hair apart: the one seen more often is kept
    traj = _translating(20, seed=2)
    traj = np.concatenate([traj, traj[:, :1] + 1e-4], axis=1)
    seen = np.ones(traj.shape[:2], dtype=bool)
    seen[1:, 0] = False
    sel = select_nodes(traj, seen, 20)
    assert len(sel) <= 20 and 20 in sel and 0 not in sel
    assert len(select_nodes(traj, seen, 100)) == traj.shape[1]
    few = select_nodes(traj, seen, 5)
    assert 1 <= len(few) <= 5
    # the kept ones are spread: their smallest pairwise distance beats 5 random picks'
    d = np.linalg.norm(traj[0][few][:, None] - traj[0][few][None], axis=-1)
    rnd = np.random.default_rng(0).choice(traj.shape[1], len(few), replace=False)
    dr = np.linalg.norm(traj[0][rnd][:, None] - traj[0][rnd][None], axis=-1)
    assert d[np.triu_indices(len(few), 1)].min() > dr[np.triu_indices(len(few), 1)].min()


def test_complete_fills_unseen_times_from_rigid_neighbours():
    truth = _translating(10, times=7, shift=(0.6, 0.2, 0.0), seed=3)
    seen = np.ones(truth.shape[:2], dtype=bool)
    seen[3:, 0] = False  # node 0 lost after the third time: held constant
    start = truth.copy()
    start[3:, 0] = truth[2, 0]
    f = lambda a: torch.tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    quats = torch.zeros(7, 10, 4)
    quats[..., 0] = 1
    sc = MotionScaffold(
        quats, f(start), torch.ones(10), torch.from_numpy(curve_distance_edges(truth, 6))
    )
    before = np.linalg.norm(start[:, 0] - truth[:, 0], axis=1).max()
    sc.complete(seen, steps=300)
    got = sc.trans.numpy()
    after = np.linalg.norm(got[:, 0] - truth[:, 0], axis=1).max()
    assert before > 0.3 and after < 0.1 * before
    np.testing.assert_allclose(got[seen], truth[seen], atol=1e-6)  # the seen stay put


def _fixed_scene(size=40, times=5):
    k = intrinsics_from_fov(np.radians(50.0), size, size)
    pose = look_at(np.array([0.0, -3.0, 0.0]), np.zeros(3))
    cam = Camera(k, pose.R, pose.t, size, size)
    depth = np.full((times, size, size), 3.0, dtype=np.float32)  # a wall at y = 0
    # an object 1 unit in front of the wall slides right over columns 5-15 ... 25-35
    for t in range(times):
        depth[t, 10:30, 5 + 5 * t : 15 + 5 * t] = 2.0
    scene = SceneData(
        np.zeros((times, size, size, 3), dtype=np.float32),
        (cam,) * times,
        np.linspace(0, 1, times),
        depths=depth,
        views=np.zeros(times, dtype=int),
    )
    return scene, cam


def test_moving_tracks_tell_objects_from_shadows_and_static_points():
    from motion4d.geometry.camera import backproject

    scene, cam = _fixed_scene()
    times = len(scene.times)
    px = np.full((times, 3, 2), np.nan)
    for t in range(times):
        px[t, 0] = (10.5 + 5 * t, 20.5)  # on the object, moving with it
        px[t, 1] = (10.5 + 5 * t, 35.5)  # on the wall below it: a shadow sliding along
        px[t, 2] = (37.5, 5.5)  # a wall point
    pts = np.stack(
        [
            backproject(
                cam, px[t], scene.depths[t][px[t, :, 1].astype(int), px[t, :, 0].astype(int)]
            )
            for t in range(times)
        ]
    )
    got = moving_tracks(pts, px, np.zeros(3, dtype=int), scene)
    np.testing.assert_array_equal(got, [True, False, False])
    # a camera that moves cannot compare a pixel's depths over time: only motion counts
    moved = [Camera(cam.K, cam.R, cam.t + np.array([0.01 * t, 0, 0]), 40, 40) for t in range(times)]
    got = moving_tracks(pts, px, np.zeros(3, dtype=int), replace(scene, cameras=tuple(moved)))
    np.testing.assert_array_equal(got, [True, True, False])
    # against an empty background (no depth: infinitely far) the object still moves
    empty = np.where(scene.depths < 3.0, scene.depths, np.inf)
    got = moving_tracks(pts[:, :1], px[:, :1], np.zeros(1, dtype=int), replace(scene, depths=empty))
    np.testing.assert_array_equal(got, [True])


def test_gaussians_blend_the_attached_node_and_its_curve_neighbours(tmp_path):
    from motion4d.fourd.gaussians import Gaussians
    from motion4d.fourd.model import load_model
    from motion4d.fourd.scaffold import ScaffoldModel

    shift = np.array([0.4, 0.0, 0.0])
    rng = np.random.default_rng(4)
    moving = rng.uniform(0, 0.3, (6, 3))
    still = moving + 0.02  # each static node right beside a moving one
    traj = np.stack([np.concatenate([moving + t * shift, still]) for t in (0.0, 0.5, 1.0)])
    groups = np.array([1] * 6 + [0] * 6)
    f = lambda a: torch.tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    quats = torch.zeros(3, 12, 4)
    quats[..., 0] = 1
    edges = torch.from_numpy(curve_distance_edges(traj, 4, groups))
    sc = MotionScaffold(quats, f(traj), torch.full((12,), 0.1), edges)
    # Gaussians at the static nodes; the first six attached to the moving nodes beside
    pts = np.concatenate([still, still])
    g = Gaussians.from_points(pts, np.full(pts.shape, 0.5), rng=0)
    attach = np.concatenate([np.arange(6), np.arange(6, 12)])
    meta = {"times": [0.0, 0.5, 1.0], "skin_k": 4}
    model = ScaffoldModel(g, np.zeros(12, dtype=int), sc, meta, attach)
    d = model.means_at(1.0) - model.means_at(0.0)
    np.testing.assert_allclose(d[:6], np.tile(shift, (6, 1)), atol=1e-4)
    np.testing.assert_allclose(d[6:], 0.0, atol=1e-4)
    model.save(tmp_path / "sc.npz")
    back = load_model(tmp_path / "sc.npz")
    np.testing.assert_array_equal(back.attach, attach)
    np.testing.assert_allclose(back.means_at(0.75), model.means_at(0.75), atol=1e-6)
    with pytest.raises(ValueError, match="attach"):
        ScaffoldModel(g, np.zeros(12, dtype=int), sc, meta, np.full(12, 12))


def _two_clusters(moving_views, shift):
    """A cluster translating by `shift` over times 0, 0.5, 1 beside a still one, 4 views."""
    from motion4d.fourd.gaussians import Gaussians

    rng = np.random.default_rng(0)
    moving = rng.uniform(-0.2, 0.2, (50, 3)) + np.array([0.25, 0.0, 0.15])
    still = rng.uniform(-0.2, 0.2, (50, 3)) + np.array([-0.35, 0.0, -0.15])
    pts = np.concatenate([moving, still])
    g = Gaussians.from_points(pts, rng.uniform(0.2, 1.0, (100, 3)), opacity=0.9, rng=0)
    k = intrinsics_from_fov(np.radians(40.0), 32, 32)
    cams = []
    for v in range(4):
        az = 2 * np.pi * v / 4 + 0.3
        pose = look_at(np.array([3.0 * np.cos(az), 3.0 * np.sin(az), 1.0]), np.zeros(3))
        cams.append(Camera(k, pose.R, pose.t, 32, 32))

    def offset(t):
        off = torch.zeros(100, 3)
        off[:50] = torch.tensor(t * shift, dtype=torch.float32)
        return off

    return SceneData(**moving_views(g, cams, (0.0, 0.5, 1.0), offset)), moving, still


def test_fit_moves_the_moving_cluster_and_not_the_static_one(moving_views):
    from motion4d.fourd.scaffold import ScaffoldModel

    shift = np.array([0.3, 0.0, 0.0])
    scene, moving, still = _two_clusters(moving_views, shift)
    model = ScaffoldModel.fit(scene, iters=60, init="depth", seed=0, num_init=400)
    m0, m1 = model.means_at(0.0), model.means_at(1.0)
    near_moving = np.linalg.norm(m0[:, None] - moving[None], axis=-1).min(1) < 0.1
    near_still = np.linalg.norm(m0[:, None] - still[None], axis=-1).min(1) < 0.1
    assert near_moving.sum() >= 5 and near_still.sum() >= 5
    np.testing.assert_allclose(
        np.median(m1[near_moving] - m0[near_moving], axis=0), shift, atol=0.05
    )
    # the static cluster's Gaussians blend static nodes only, which start still
    assert np.abs(np.median(m1[near_still] - m0[near_still], axis=0)).max() < 0.02


def test_fit_reattaches_after_a_densification_that_keeps_the_count(moving_views, monkeypatch):
    # review of issue 13: the attachment was rebuilt only when the Gaussian count
    # changed, so a step that prunes k and clones k left it on the old rows
    from motion4d.fourd import densify_ops, scaffold
    from motion4d.fourd.densify import DensifyStrategy

    calls, final = [], {}
    real_attach = scaffold._attach

    def spy(*args):
        calls.append(args)
        return real_attach(*args)

    class PruneKCloneK(DensifyStrategy):
        def step_post_backward(self, params, optimizer, state, out, step, scene_extent):
            if step != 3:  # the last of 4 steps
                return False
            ref = params["ref_time"]
            first = torch.nonzero(ref == 0)[:, 0]
            k = len(first) // 2
            drop = torch.zeros(len(ref), dtype=torch.bool)
            drop[first[:k]] = True  # half of the first time's Gaussians
            densify_ops.prune(params, optimizer, ~drop)
            clone = torch.zeros(int((~drop).sum()), dtype=torch.bool)
            clone[-k:] = True  # as many copies of the last time's
            densify_ops.grow(params, optimizer, clone, torch.zeros_like(clone))
            final.update({k: v.detach().clone() for k, v in params.items()}, before=len(ref))
            return True

    monkeypatch.setattr(scaffold, "_attach", spy)
    monkeypatch.setattr(scaffold, "DensifyStrategy", PruneKCloneK)
    scene, _, _ = _two_clusters(moving_views, np.array([0.3, 0.0, 0.0]))
    model = scaffold.ScaffoldModel.fit(scene, iters=4, init="depth", seed=0, num_init=400)
    assert final["before"] == len(final["means"])  # same count, other rows
    np.testing.assert_array_equal(model.gaussians.params["means"], final["means"])
    ref = final["ref_time"].numpy().astype(np.int64)
    np.testing.assert_array_equal(model.ref_index, ref)
    # a fresh attachment of the final rows (the swap was the last step: nodes as fitted)
    group = final["group"].numpy().astype(np.int64)
    fresh = real_attach(model.scaffold.trans, ref, final["means"], calls[0][3], group)
    np.testing.assert_array_equal(model.attach, fresh)
