"""The default dense video segmentation (``graphcut``): k-means layers, merged, grouped, MRF.

The pipeline of `graphcut_labels`, one step per function (each is tested on its own):

1. `kmeans_video_layers`: k-means of each frame's flow into more clusters than asked,
   linked over time into layers (`link_clusters`: by overlap with the previous frame's
   layers carried along the flow, a few frames' memory, new ids for new layers), the
   background (`background_label`) as 0; layers of too little support over time are
   absorbed (`motion4d.segment.layer_support.prune_layers`);
2. `merge_similar_layers`: layers that one motion describes merge (Wang & Adelson [1]_);
   steps 1-3 run on a grid of about 320 pixels;
3. `group_layers`: the most object-like layers are the objects (`select_objects`), the
   others, camera-induced layers of the background, group 0;
4. `grabcut_pass` (repeated, GrabCut [3]_): a motion cost per group (`layer_motion_cost`:
   its best layer's Gaussian likelihood), a colour GMM per group, the labels propagated
   from the previous frame, contrast-sensitive Potts smoothness, solved by alpha-expansion
   [2]_, on multilevel bands (`near_boundaries`, Lombaert et al. [4]_).

References
----------
.. [1] J. Y. A. Wang, E. H. Adelson, "Representing moving images with layers",
   IEEE Transactions on Image Processing 3(5), 1994.
.. [2] Y. Boykov, O. Veksler, R. Zabih, "Fast approximate energy minimization
   via graph cuts", IEEE TPAMI 23(11), 2001.
.. [3] C. Rother, V. Kolmogorov, A. Blake, "GrabCut: interactive foreground
   extraction using iterated graph cuts", SIGGRAPH 2004.
.. [4] H. Lombaert, Y. Sun, L. Grady, C. Xu, "A multilevel banded graph cuts method for
   fast image segmentation", ICCV 2005.
"""

from __future__ import annotations

import numpy as np

from motion4d._validate import check_int
from motion4d.io.image import resize_images
from motion4d.segment import temporal
from motion4d.segment.layer_naming import background_label, name_layers, select_objects
from motion4d.segment.layer_support import prune_layers
from motion4d.segment.motion_layers import (
    fit_affine_flow,
    fit_homography_flow,
    motion_layers,
    motion_residuals,
)

__all__ = [
    "grabcut_pass",
    "graphcut_labels",
    "group_layers",
    "kmeans_video_layers",
    "layer_motion_cost",
    "link_clusters",
    "merge_similar_layers",
    "near_boundaries",
]


def graphcut_labels(
    frames: np.ndarray,
    flows: np.ndarray,
    motion: np.ndarray,
    *,
    num_layers: int | None,
    rng: np.random.Generator,
    background_layers: int = 3,
    smoothness: float = 50.0,
    color_weight: float = 1.0,
    temporal_weight: float = 1.0,
    num_iter: int = 3,
    tol: float = 1e-3,
    min_sigma: float = 0.25,
    max_cost: float = 10.0,
    refine: bool = True,
    max_cycles: int = 1,
    band: int | None = 32,
) -> np.ndarray:
    """Motion + appearance Potts MRF (GrabCut-style) from k-means layers.

    The flow of each frame is clustered into ``K - 1 + background_layers``
    layers (k-means, identities kept along the flow); `select_objects` names the
    ``K - 1`` most object-like of them the objects and the others, the
    camera-induced layers of a scene that one homography does not describe
    (parallax between near and far surfaces, reflections), the background. The
    MRF then labels pixels with the K groups: a group's motion cost is the
    lowest of its layers' costs (a homography per background layer, an affine
    motion per object), plus a colour GMM per group over the video and the
    labels propagated from the previous frame, with GrabCut's contrast-sensitive
    Potts weights, by alpha-expansion.

    Layers that one motion describes are merged first (`merge_similar_layers`),
    so the extra clusters split nothing that moves as one. The MRF runs
    GrabCut iterations (colour models re-fitted to the previous labels) until
    fewer than a fraction `tol` of the pixels change label, at most `num_iter`,
    as multilevel banded graph cuts (Lombaert et al., ICCV 2005): on
    frames longer than 480 pixels the first pass runs on the grid of about 320
    pixels, and each later pass at full resolution relabels only the pixels
    within `band` pixels of a boundary; ``band=None`` relabels every pixel at
    full resolution in every pass.
    """
    background_layers = check_int(background_layers, "background_layers", minimum=1)
    # counting and merging layers needs the motions of regions, not every pixel:
    # both run on a grid of about 320 pixels along the longer side (flow
    # vectors keep their pixel units, so residual thresholds are unchanged)
    stride = max(1, round(max(motion.shape[1:3]) / 320))
    coarse = motion[:, ::stride, ::stride]
    if num_layers is None:
        found = motion_layers(coarse[len(motion) // 2], rng=rng)
        k = max(2, len(found.motions)) if found else 2
    else:
        k = num_layers
    num_sub = k - 1 + int(background_layers)
    csub = kmeans_video_layers(coarse, num_sub, rng, step=stride)
    csub = merge_similar_layers(prune_layers(csub), coarse)
    group = group_layers(csub, coarse, k)
    ids, inverse = np.unique(csub, return_inverse=True)  # compact ids (-1 first if any)
    # the video-long label maps of the passes at 2 bytes a pixel (ids stay below num_sub)
    dtype = np.int16 if num_sub < 2**15 else np.int32
    csub = (inverse.reshape(csub.shape) - int(ids[0] < 0)).astype(dtype)
    group = group[ids[ids >= 0]]
    cseg = np.where(csub >= 0, group[np.maximum(csub, 0)], -1).astype(dtype)
    h, w = frames.shape[1:3]
    if not refine or k < 2:
        return resize_images(cseg, (h, w), nearest=True)
    k = int(group.max()) + 1
    passes = {
        "group": group,
        "num_groups": k,
        "rng": rng,
        "smoothness": smoothness,
        "color_weight": color_weight,
        "temporal_weight": temporal_weight,
        "min_sigma": min_sigma,
        "max_cost": max_cost,
        "max_cycles": max_cycles,
    }
    num_iter = int(num_iter)
    if num_iter > 0 and stride > 1 and band is not None:
        # multilevel banded graph cuts: the first pass on the coarse grid, the
        # others at full resolution near the boundaries it found
        cseg, csub, _ = grabcut_pass(
            resize_images(frames, coarse.shape[1:3]),
            coarse,
            coarse[:-1] / stride,
            cseg,
            csub,
            band=None,
            **passes,
        )
        num_iter -= 1
        first_band, done = band, 1
    else:
        first_band, done = None, 0
    seg = resize_images(cseg, (h, w), nearest=True)
    sub = resize_images(csub, (h, w), nearest=True)
    for it in range(num_iter):
        seg, sub, changed = grabcut_pass(
            frames, motion, flows, seg, sub, band=band if it > 0 else first_band, **passes
        )
        if done + it > 0 and changed < tol:
            break  # converged: GrabCut iterates until the labels settle
    return seg


def grabcut_pass(
    frames: np.ndarray,
    motion: np.ndarray,
    flows: np.ndarray,
    seg: np.ndarray,
    sub: np.ndarray,
    *,
    group: np.ndarray,
    num_groups: int,
    band: int | None,
    rng: np.random.Generator,
    smoothness: float,
    color_weight: float,
    temporal_weight: float,
    min_sigma: float,
    max_cost: float,
    max_cycles: int,
) -> tuple[np.ndarray, np.ndarray, float]:
    """One GrabCut iteration of `graphcut_labels` over the video: groups and layers.

    The colour GMMs are fitted to `seg`; every frame is then relabelled by
    alpha-expansion (only within `band` pixels of the boundaries of `seg` when
    `band` is given), and each pixel moves to the best layer of its new group.
    `seg` and `sub` are relabelled in place, a frame at a time (no second label video
    is held); returns them and the fraction of the pixels whose group changed.
    """
    from motion4d.segment.graphcut import (
        alpha_expansion,
        gmm_color_cost,
        grabcut_weights,
        temporal_data_cost,
    )

    k = num_groups
    homography = group == 0
    color = gmm_color_cost(frames, seg, k, rng=rng) if color_weight > 0 else None
    changed = 0
    for t in range(len(frames)):
        layer_cost = layer_motion_cost(
            motion[t], sub[t], homography, min_sigma=min_sigma, max_cost=max_cost
        )
        cost = np.stack([layer_cost[group == g].min(axis=0) for g in range(k)])
        if color is not None:
            cost = cost + color_weight * color[0][:, color[1][t]]
        if t > 0 and temporal_weight > 0:  # frame t - 1 holds its new labels already
            prop = temporal.propagate_labels(seg[t - 1], flows[t - 1])
            cost = cost + temporal_weight * temporal_data_cost(prop, k)
        init = np.where(seg[t] >= 0, seg[t], np.argmin(cost, axis=0))
        free = None if band is None else near_boundaries(init, band)
        # the groups this frame can take: those it holds and those some free pixel prefers
        # (expanding a group absent from the frame and nowhere the cheapest could only trade
        # data cost for fewer boundaries of the others: not worth a max-flow per frame)
        best = np.argmin(cost, axis=0)
        used = np.union1d(init, best if free is None else best[free])
        res = alpha_expansion(
            cost[used],
            grabcut_weights(frames[t]),  # not cached: 32 bytes a pixel and frame
            smoothness=smoothness,
            labels=np.searchsorted(used, init),
            max_cycles=max_cycles,
            free=free,
        )
        new = used[res.labels]
        changed += int(np.count_nonzero(new != seg[t]))
        seg[t] = new
        # each pixel moves to the cheapest layer of its new group
        masked = np.where(group[:, None, None] == new[None], layer_cost, np.inf)
        sub[t] = np.argmin(masked, axis=0)
    return seg, sub, changed / seg.size


def kmeans_video_layers(
    motion: np.ndarray,
    num_labels: int,
    rng: np.random.Generator,
    *,
    step: float = 1.0,
    min_overlap: float = 0.5,
    memory: int = 5,
) -> np.ndarray:
    """K-means of each frame's flow, clusters linked over time into layers (0 = background).

    Each frame's flow is clustered into `num_labels` clusters (k-means over-segments the
    motions on purpose), and clusters that one motion describes are merged at once
    (`merge_similar_layers` on the frame). The clusters are then linked one to one to the
    layers of the previous frame carried along the flow (`link_clusters`); a cluster that
    continues no layer revives a layer last seen at most `memory` frames before on the
    same pixels, or starts a new layer. The ids therefore name one layer over the whole
    video, as long as it lives (a number of layers not bounded by `num_labels`: the
    earlier scheme, a permutation of the `num_labels` cluster ids in every frame, gave a
    layer's id to whatever cluster overlapped it when the clusters changed, and so swapped
    identities); `merge_similar_layers` on the video joins the layers that one motion
    describes. `step` is the grid spacing of `motion` in pixels of its flow vectors (a
    subsampled flow keeps the vectors of full resolution).
    """
    from motion4d.segment.flow_cluster import kmeans_flow

    nt, h, w = motion.shape[:3]
    out = np.full((nt, h, w), -1, np.int32)
    seen: dict[int, tuple[int, np.ndarray]] = {}
    next_id = 0
    for t in range(nt):
        lab = kmeans_flow(motion[t], num_labels, rng=rng)
        # clusters of one motion are one layer in this frame already
        lab = merge_similar_layers(lab[None], motion[t][None])[0]
        if t == 0:
            bg = max(background_label(lab), 0)
            lut = np.arange(num_labels)
            lut[[0, bg]] = lut[[bg, 0]]
            lab = np.where(lab >= 0, lut[np.maximum(lab, 0)], -1).astype(np.int32)
            next_id = num_labels
        else:
            ref = temporal.propagate_labels(out[t - 1], motion[t - 1] / step)
            dormant = {i: m for i, (last, m) in seen.items() if t - last <= memory}
            lab, next_id = link_clusters(
                lab, ref, next_id, dormant=dormant, min_overlap=min_overlap
            )
        out[t] = lab
        for i in np.unique(lab[lab >= 0]):
            seen[int(i)] = (t, lab == i)
    return out


def link_clusters(
    labels: np.ndarray,
    reference: np.ndarray,
    next_id: int,
    *,
    dormant: dict[int, np.ndarray] | None = None,
    min_overlap: float = 0.5,
) -> tuple[np.ndarray, int]:
    """Give the clusters of `labels` the ids of the layers of `reference` they continue.

    Clusters and layers of `reference` (the previous frame's layers carried along the
    flow) are paired one to one, greedily by decreasing overlap (the matching of
    overlap-based trackers), where the overlap is at least `min_overlap` of the cluster
    or of the layer (the cluster continues the layer, or the layer lives on in it). An
    unpaired cluster is paired the same way with the `dormant` layers (ids absent from
    `reference`, with the mask where each was last seen), and takes a new id `next_id`,
    `next_id + 1`, ... otherwise. One to one, a layer's id cannot spread to the clusters
    around it: the pieces of a layer that k-means split get new ids, which
    `merge_similar_layers` joins again by their motions.

    Returns
    -------
    labels : ndarray of shape (H, W), int32
        The linked ids (-1 kept).
    next_id : int
        The first id still unused.
    """
    clusters = [int(c) for c in np.unique(labels[labels >= 0])]
    masks = {c: labels == c for c in clusters}
    candidates = [{int(i): reference == i for i in np.unique(reference[reference >= 0])}]
    candidates.append({i: m for i, m in (dormant or {}).items() if i not in candidates[0]})
    lut: dict[int, int] = {}
    for layers in candidates:
        free = [c for c in clusters if c not in lut]
        ids = list(layers)
        if not free or not ids:
            continue
        overlap = np.array([[np.count_nonzero(masks[c] & layers[i]) for i in ids] for c in free])
        size_c = np.array([masks[c].sum() for c in free])[:, None]
        size_l = np.array([layers[i].sum() for i in ids])[None]
        ok = (overlap >= min_overlap * size_c) | (overlap >= min_overlap * size_l)
        # greedy by decreasing overlap: a layer continues in the cluster that holds most
        # of it (the largest piece of a wall that k-means split keeps the wall's id)
        taken: set[int] = set()
        order = np.unravel_index(np.argsort(-overlap, axis=None), overlap.shape)
        for r, c in zip(*order, strict=True):
            if ok[r, c] and overlap[r, c] > 0 and free[r] not in lut and c not in taken:
                lut[free[r]] = ids[c]
                taken.add(c)
    out = np.full(labels.shape, -1, np.int32)
    for c in clusters:
        if c not in lut:
            lut[c], next_id = next_id, next_id + 1
        out[masks[c]] = lut[c]
    return out, next_id


def merge_similar_layers(
    layers: np.ndarray,
    motion: np.ndarray,
    *,
    noise_factor: float = 2.0,
    min_distance: float = 0.5,
    num_frames: int = 8,
) -> np.ndarray:
    """Merge layers whose motions predict the same flow (Wang & Adelson's merging).

    A homography is fitted to each layer in the frames where it holds at least 50
    pixels. Two layers move as one when, on up to `num_frames` frames spread over
    those that hold both, the flows their two motions predict on the pixels of both
    differ (median distance over the pixels, then over the frames) by less than
    ``max(min_distance, noise_factor * r)`` pixels, r being the median over those
    frames of the larger of the two layers' median fitting residuals: a difference
    their own fitting noise explains. The closest pair merges first and the test
    repeats (only the merged layer's fits are redone) until no pair passes, so
    over-clustering the flow splits nothing that moves as one.
    """
    nt = motion.shape[0]
    out = layers.copy()
    fits: dict[tuple[int, int], tuple[np.ndarray, float] | None] = {}

    def fit(i: int, t: int):
        if (i, t) not in fits:
            mask = out[t] == i
            model = fit_homography_flow(motion[t], mask) if mask.sum() >= 50 else None
            if model is not None:
                ys, xs = np.nonzero(mask)
                r = np.linalg.norm(_flow_at(model, xs, ys) - motion[t][ys, xs], axis=-1)
                model = (model, float(np.nanmedian(r)))
            fits[i, t] = model
        return fits[i, t]

    def margin(i: int, j: int) -> float:
        both = np.flatnonzero(present[i] & present[j])
        if not len(both):
            return np.inf
        spread = np.linspace(0, len(both) - 1, min(len(both), num_frames)).round()
        pick = both[np.unique(spread.astype(int))]
        dists, noise = [], []
        for t in pick:
            fi, fj = fit(i, t), fit(j, t)
            if fi is None or fj is None:
                continue
            ys, xs = np.nonzero((out[t] == i) | (out[t] == j))
            d = np.linalg.norm(_flow_at(fi[0], xs, ys) - _flow_at(fj[0], xs, ys), axis=-1)
            dists.append(float(np.nanmedian(d)))
            noise.append(max(fi[1], fj[1]))
        if not dists:
            return np.inf
        limit = max(min_distance, noise_factor * float(np.median(noise)))
        return float(np.median(dists)) / limit

    ids = [int(i) for i in np.unique(out[out >= 0])]
    present = {i: (out == i).reshape(nt, -1).sum(axis=1) >= 50 for i in ids}
    pairs = {(i, j): margin(i, j) for a, i in enumerate(ids) for j in ids[a + 1 :]}
    while pairs:
        (i, j), best = min(pairs.items(), key=lambda kv: kv[1])
        if best >= 1.0:
            break
        out[out == j] = i
        ids.remove(j)
        present[i] = (out == i).reshape(nt, -1).sum(axis=1) >= 50
        for key in [k for k in fits if k[0] in (i, j)]:
            del fits[key]
        pairs = {p: m for p, m in pairs.items() if j not in p and i not in p}
        for k in ids:
            if k != i:
                pairs[min(i, k), max(i, k)] = margin(min(i, k), max(i, k))
    return out


def _flow_at(model: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """(N, 2) flow ``M(x) - x`` that a 3 x 3 motion predicts at the pixels (xs, ys)."""
    x = xs.astype(np.float64)
    y = ys.astype(np.float64)
    d = model[2, 0] * x + model[2, 1] * y + model[2, 2]
    d = np.where(np.abs(d) < 1e-12, 1e-12, d)
    u = (model[0, 0] * x + model[0, 1] * y + model[0, 2]) / d - x
    v = (model[1, 0] * x + model[1, 1] * y + model[1, 2]) / d - y
    return np.stack([u, v], axis=-1)


def group_layers(layers: np.ndarray, motion: np.ndarray, num_groups: int) -> np.ndarray:
    """Look-up table layer id -> group: 0 the background, 1.. the kept objects.

    `select_objects` keeps the ``num_groups - 1`` most object-like layers; the
    others, camera-induced layers of the background, all map to group 0.
    """
    num = int(layers.max()) + 1
    if num <= 0:
        return np.zeros(1, np.int32)
    kept = select_objects(name_layers(layers), motion, num_groups)
    sel = layers >= 0
    pairs = np.zeros((num, int(kept.max()) + 1), np.int64)
    np.add.at(pairs, (layers[sel], kept[sel]), 1)
    target = pairs.argmax(axis=1)
    objects = [g for g in np.unique(target) if g != 0]
    remap = {0: 0, **{int(g): n + 1 for n, g in enumerate(objects)}}
    return np.array([remap[int(g)] for g in target], np.int32)


def layer_motion_cost(
    flow: np.ndarray,
    labels: np.ndarray,
    homography: np.ndarray,
    *,
    min_sigma: float,
    max_cost: float,
) -> np.ndarray:
    """Gaussian negative log-likelihood (nats) of the flow under each layer's motion.

    Background layers (``homography[k]``) get a homography, the camera motion of
    a planar or distant surface; the others an affine motion (Wang & Adelson).
    Each layer's per-axis noise variance is estimated robustly from its own
    residuals: for an isotropic 2-D Gaussian ``r^2 / s^2`` is chi-square with 2
    degrees of freedom, whose median is 2 ln 2, so ``s^2 = median(r^2) / (2 ln 2)``
    (floored at `min_sigma`^2, the flow's precision). A layer that fits loosely
    (parallax, a non-rigid object) thus gets a wider likelihood instead of a
    hard truncation; the cost is clipped at `max_cost`.
    """
    h, w = labels.shape
    num_labels = len(homography)
    out = np.full((num_labels, h, w), max_cost, np.float64)
    sizes = np.bincount(labels[labels >= 0].ravel(), minlength=num_labels)
    for k in np.flatnonzero(sizes[:num_labels] >= 50):
        mask = labels == k
        fit = fit_homography_flow if homography[k] else fit_affine_flow
        model = fit(flow, mask)
        if model is None:
            continue
        r2 = motion_residuals(flow, model[None])[0] ** 2
        sel = mask & np.isfinite(r2)
        if not sel.any():
            continue
        s2 = max(float(np.median(r2[sel])) / (2.0 * np.log(2.0)), min_sigma**2)
        nll = r2 / (2.0 * s2) + np.log(2.0 * np.pi * s2)
        out[k] = np.minimum(np.where(np.isfinite(nll), nll, max_cost), max_cost)
    # truncation before the shift: a pixel no layer explains (an outlier of every
    # motion) costs the same under all of them, and colour and smoothness decide
    return out - out.min(axis=0, keepdims=True)


def near_boundaries(labels: np.ndarray, radius: int) -> np.ndarray:
    """Pixels within `radius` pixels of a boundary between two labels."""
    from scipy import ndimage

    edge = np.zeros(labels.shape, bool)
    edge[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    edge[:, :-1] |= labels[:, 1:] != labels[:, :-1]
    edge[1:] |= labels[1:] != labels[:-1]
    edge[:-1] |= labels[1:] != labels[:-1]
    if not edge.any():
        return edge
    return ndimage.distance_transform_edt(~edge) <= radius
