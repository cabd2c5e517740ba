"""Potts MRF labelling by graph cuts: alpha-expansion with contrast-sensitive weights.

The energy of a labelling f of the pixels P with neighbourhood system N is

    E(f) = sum_p D_p(f_p) + lambda * sum_{(p, q) in N} s_pq [f_p != f_q],

the generalized Potts model of Boykov, Veksler and Zabih [1]_, with the
contrast-sensitive weights ``s_pq = exp(-|p - q|^2 / c1 - |I(p) - I(q)|^2 / c2)``
that let label boundaries follow image edges [3]_. It is minimised by
alpha-expansion [1]_: for every label alpha in turn, the best move in which any
set of pixels switches to alpha is a binary problem whose energy is submodular
for a metric smoothness term; it is built as an s-t graph with the
construction of Kolmogorov and Zabih [2]_ and solved exactly by the max-flow of
PyMaxflow (Boykov-Kolmogorov algorithm [4]_). Cycles over the labels repeat
until no expansion lowers the energy; the result is within a factor 2 of the
global optimum for the Potts model, and exact for two labels.

`motion_data_cost`, `color_data_cost` and `temporal_data_cost` build the data
term D of a motion segmentation: the truncated flow residual under each
layer's motion, the negative log-likelihood of the pixel colour under a
colour histogram of each layer, and a penalty for disagreeing with the labels
propagated from the previous frame. `refine_labels` combines them.

References
----------
.. [1] Y. Boykov, O. Veksler, R. Zabih, "Fast approximate energy minimization
   via graph cuts", IEEE TPAMI 23(11), 2001.
.. [2] V. Kolmogorov, R. Zabih, "What energy functions can be minimized via
   graph cuts?", IEEE TPAMI 26(2), 2004.
.. [3] Y. Boykov, M.-P. Jolly, "Interactive graph cuts for optimal boundary &
   region segmentation of objects in N-D images", ICCV 2001.
.. [4] Y. Boykov, V. Kolmogorov, "An experimental comparison of min-cut/max-flow
   algorithms for energy minimization in vision", IEEE TPAMI 26(9), 2004.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion4d._validate import check_image, check_positive

__all__ = [
    "ExpansionResult",
    "PairwiseWeights",
    "alpha_expansion",
    "color_data_cost",
    "contrast_weights",
    "motion_data_cost",
    "potts_energy",
    "refine_labels",
    "temporal_data_cost",
]

_OFFSETS = {4: ((0, 1), (1, 0)), 8: ((0, 1), (1, 0), (1, 1), (1, -1))}


@dataclass(frozen=True)
class PairwiseWeights:
    """Potts weights s_pq of the edges of a 4- or 8-connected pixel grid.

    Attributes
    ----------
    offsets : tuple of (int, int)
        (dy, dx) of each edge family; the edge joins (y, x) and (y + dy, x + dx).
    weights : tuple of ndarray of shape (H, W), float64
        ``weights[k][y, x]`` is the weight of the edge from (y, x) along
        ``offsets[k]`` (0 where the neighbour is outside the image).
    """

    offsets: tuple
    weights: tuple

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the grid."""
        return self.weights[0].shape


def contrast_weights(
    image: np.ndarray,
    *,
    c1: float = 1.0,
    c2: float | None = None,
    connectivity: int = 8,
) -> PairwiseWeights:
    """Contrast-sensitive Potts weights ``exp(-|p - q|^2 / c1 - |I(p) - I(q)|^2 / c2)``.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3)
        Frame (uint8 or float in [0, 1]).
    c1 : float, default 1.0
        Spatial scale: axis edges (|p - q|^2 = 1) get the factor ``exp(-1 / c1)``,
        diagonal edges (|p - q|^2 = 2) the smaller ``exp(-2 / c1)``.
    c2 : float, optional
        Colour scale; by default ``2 <|I(p) - I(q)|^2>``, twice the mean squared
        colour difference of neighbours (Boykov & Jolly's choice [3]_).
    connectivity : {4, 8}, default 8

    Returns
    -------
    PairwiseWeights
    """
    img = check_image(image, "image")
    c1 = check_positive(c1, "c1")
    if connectivity not in _OFFSETS:
        raise ValueError(f"connectivity must be 4 or 8; got {connectivity!r}")
    img = img.astype(np.float64)
    if img.ndim == 2:
        img = img[..., None]
    h, w = img.shape[:2]
    diffs, dists, valids = [], [], []
    for dy, dx in _OFFSETS[connectivity]:
        d = np.zeros((h, w))
        valid = np.zeros((h, w), bool)
        ys = slice(0, h - dy)
        xs = slice(max(0, -dx), w - max(0, dx))
        yq = slice(dy, h)
        xq = slice(max(0, dx), w - max(0, -dx) if dx < 0 else w)
        diff = img[ys, xs] - img[yq, xq]
        d[ys, xs] = np.sum(diff * diff, axis=2)
        valid[ys, xs] = True
        diffs.append(d)
        dists.append(float(dy * dy + dx * dx))
        valids.append(valid)
    if c2 is None:
        total = sum(float(d[v].sum()) for d, v in zip(diffs, valids, strict=True))
        count = sum(int(v.sum()) for v in valids)
        c2 = 2.0 * total / max(count, 1)
        if c2 <= 0:
            c2 = 1.0
    else:
        c2 = check_positive(c2, "c2")
    weights = tuple(
        np.where(v, np.exp(-dist / c1 - d / c2), 0.0)
        for d, dist, v in zip(diffs, dists, valids, strict=True)
    )
    return PairwiseWeights(_OFFSETS[connectivity], weights)


def _edge_pairs(shape: tuple[int, int], offsets: tuple) -> list[tuple[np.ndarray, np.ndarray]]:
    """Flat (p, q) indices of each edge family, restricted to in-image edges."""
    h, w = shape
    idx = np.arange(h * w).reshape(h, w)
    pairs = []
    for dy, dx in offsets:
        ys = slice(0, h - dy)
        xs = slice(max(0, -dx), w - max(0, dx))
        yq = slice(dy, h)
        xq = slice(max(0, dx), w - max(0, -dx) if dx < 0 else w)
        pairs.append((idx[ys, xs].ravel(), idx[yq, xq].ravel()))
    return pairs


def _edges(pairwise: PairwiseWeights, smoothness: float):
    """Concatenated (p, q, lambda * s_pq) of every grid edge."""
    pairs = _edge_pairs(pairwise.shape, pairwise.offsets)
    ps, qs, ws = [], [], []
    for (p, q), wgt in zip(pairs, pairwise.weights, strict=True):
        ps.append(p)
        qs.append(q)
        ws.append(smoothness * wgt.ravel()[p])
    return np.concatenate(ps), np.concatenate(qs), np.concatenate(ws)


def potts_energy(
    data_cost: np.ndarray, labels: np.ndarray, pairwise: PairwiseWeights, *, smoothness: float
) -> float:
    """Energy ``sum_p D_p(f_p) + lambda sum_pq s_pq [f_p != f_q]`` of a labelling.

    Parameters
    ----------
    data_cost : ndarray of shape (L, H, W)
    labels : ndarray of shape (H, W), int in [0, L)
    pairwise : PairwiseWeights
    smoothness : float
        lambda.

    Returns
    -------
    float
    """
    cost = np.asarray(data_cost, np.float64)
    lab = np.asarray(labels)
    flat = lab.ravel()
    return _flat_energy(
        cost.reshape(len(cost), -1), flat.astype(np.int64), *_edges(pairwise, smoothness)
    )


@dataclass(frozen=True)
class ExpansionResult:
    """Outcome of `alpha_expansion`.

    Attributes
    ----------
    labels : ndarray of shape (H, W), int32
    energy : float
        Final energy.
    energies : list of float
        Energy after each cycle over the labels, starting with the initial one
        (non-increasing).
    num_cycles : int
    """

    labels: np.ndarray
    energy: float
    energies: list
    num_cycles: int


def _expansion_move(
    alpha: int,
    labels: np.ndarray,
    cost: np.ndarray,
    p: np.ndarray,
    q: np.ndarray,
    wgt: np.ndarray,
) -> np.ndarray:
    """Best alpha-expansion of `labels` (flat) by one max-flow ([1]_, [2]_)."""
    import maxflow

    n = labels.size
    if n == 0:
        # nothing to relabel (an empty band: a frame without label boundaries); PyMaxflow
        # refuses a graph without nodes ("Iteration of zero-sized operands")
        return labels.copy()
    cur = cost[labels, np.arange(n)]
    new = cost[alpha]
    # x_p = 1 (sink side) means p takes alpha. Unary: E_p(0) = D_p(f_p), E_p(1) = D_p(alpha).
    e1 = new.copy()
    e0 = cur.copy()
    lp, lq = labels[p], labels[q]
    a = wgt * (lp != lq)  # E(0, 0)
    b = wgt * (lp != alpha)  # E(0, 1)
    c = wgt * (lq != alpha)  # E(1, 0)
    # E = A + (C - A) x_p + (0 - C) x_q + (B + C - A) (1 - x_p) x_q
    cp = c - a
    e1 += np.bincount(p, np.maximum(cp, 0.0), minlength=n)
    e0 += np.bincount(p, np.maximum(-cp, 0.0), minlength=n)
    e0 += np.bincount(q, c, minlength=n)  # -C x_q  ==  C (1 - x_q) - C
    g = maxflow.Graph[float](n, len(p))
    nodes = g.add_nodes(n)
    g.add_grid_tedges(nodes, e1, e0)
    cap = b + c - a
    use = cap > 0
    g.add_edges(p[use], q[use], cap[use], np.zeros(int(use.sum())))
    g.maxflow()
    switch = g.get_grid_segments(nodes)
    out = labels.copy()
    out[switch] = alpha
    return out


def alpha_expansion(
    data_cost: np.ndarray,
    pairwise: PairwiseWeights,
    *,
    smoothness: float = 1.0,
    labels: np.ndarray | None = None,
    max_cycles: int = 5,
    free: np.ndarray | None = None,
) -> ExpansionResult:
    """Minimise a generalized Potts energy by alpha-expansion graph cuts [1]_.

    Parameters
    ----------
    data_cost : ndarray of shape (L, H, W)
        D_p(l) >= 0 for every label l and pixel p (finite).
    pairwise : PairwiseWeights
        s_pq from `contrast_weights` (or uniform weights).
    smoothness : float, default 1.0
        lambda, the weight of the Potts term.
    labels : ndarray of shape (H, W), optional
        Initial labelling in [0, L); the per-pixel arg-min of the data cost by
        default.
    max_cycles : int, default 5
        Most cycles over all labels. With two labels a single max-flow gives
        the exact minimum and no cycles are needed.
    free : ndarray of shape (H, W), bool, optional
        Pixels allowed to change (a narrow band around the boundaries of
        `labels`, as in banded graph cuts [7]_); the others keep their label
        of `labels`, and the max-flow graphs hold only the free pixels, their
        edges to fixed neighbours folded into the data term. All pixels by
        default.

    Returns
    -------
    ExpansionResult

    Raises
    ------
    ValueError
        If shapes disagree or costs are negative or not finite.

    References
    ----------
    .. [7] H. Lombaert, Y. Sun, L. Grady, C. Xu, "A multilevel banded graph
       cuts method for fast image segmentation", ICCV 2005.
    """
    cost = np.asarray(data_cost, np.float64)
    if cost.ndim != 3:
        raise ValueError(f"data_cost must have shape (L, H, W); got {cost.shape}")
    if cost.shape[1:] != pairwise.shape:
        raise ValueError(
            f"data_cost must have the grid size {pairwise.shape} of pairwise; got {cost.shape[1:]}"
        )
    if not np.isfinite(cost).all() or (cost < 0).any():
        raise ValueError("data_cost must be finite and >= 0")
    smoothness = check_positive(smoothness, "smoothness", allow_zero=True)
    num_labels = len(cost)
    if labels is None:
        lab = np.argmin(cost, axis=0).astype(np.int64)
    else:
        lab = np.asarray(labels).astype(np.int64)
        if lab.shape != pairwise.shape:
            raise ValueError(f"labels must have shape {pairwise.shape}; got {lab.shape}")
        if lab.min() < 0 or lab.max() >= num_labels:
            raise ValueError(f"labels must lie in [0, {num_labels}); got {lab.min()}..{lab.max()}")
    flat_cost = cost.reshape(num_labels, -1)
    flat = lab.ravel()
    p, q, wgt = _edges(pairwise, smoothness)
    full = flat
    offset = 0.0
    if free is not None:
        free_flat = np.asarray(free, bool).ravel()
        if free_flat.size != flat.size:
            raise ValueError(f"free must have shape {pairwise.shape}; got {np.shape(free)}")
        full = flat.copy()
        # the fixed pixels add a constant: energies are reported for the whole labelling
        offset = _flat_energy(flat_cost, flat, p, q, wgt)
        flat_cost, flat, p, q, wgt, idx = _restrict(flat_cost, flat, p, q, wgt, free_flat)
        offset -= _flat_energy(flat_cost, flat, p, q, wgt)

    def energy(f: np.ndarray) -> float:
        return _flat_energy(flat_cost, f, p, q, wgt)

    current = energy(flat)
    energies = [current]
    cycles = 0
    if num_labels == 2:
        # two labels: the expansion of label 1 from the all-0 labelling ranges over
        # every labelling, so one max-flow gives the global minimum
        cand = _expansion_move(1, np.zeros_like(flat), flat_cost, p, q, wgt)
        e = energy(cand)
        cycles = 1
        if e < current - 1e-9 * max(1.0, abs(current)):
            flat, current = cand, e
        energies.append(current)
    elif num_labels > 2:
        for cycle in range(1, int(max_cycles) + 1):
            cycles = cycle
            improved = False
            for alpha in range(num_labels):
                cand = _expansion_move(alpha, flat, flat_cost, p, q, wgt)
                e = energy(cand)
                if e < current - 1e-9 * max(1.0, abs(current)):
                    flat, current, improved = cand, e, True
            energies.append(current)
            if not improved:
                break
    if free is not None:
        full[idx] = flat
        flat = full
    energies = [e + offset for e in energies]
    return ExpansionResult(
        flat.reshape(pairwise.shape).astype(np.int32), current + offset, energies, cycles
    )


def _flat_energy(cost, labels, p, q, wgt) -> float:
    """Potts energy of flat `labels` given flat costs (L, N) and the edge list."""
    data = cost[labels, np.arange(labels.size)].sum()
    return float(data + np.sum(wgt * (labels[p] != labels[q])))


def _restrict(cost, labels, p, q, wgt, free):
    """The energy over the `free` pixels with the others fixed (Potts edges folded in).

    An edge from a free pixel to a fixed one of label g adds ``w [l != g]`` to
    the free pixel's cost of label l; edges between fixed pixels are constant.
    """
    idx = np.flatnonzero(free)
    local = np.full(free.size, -1, np.int64)
    local[idx] = np.arange(len(idx))
    out = cost[:, idx].copy()
    for a, b in ((p, q), (q, p)):
        sel = free[a] & ~free[b]
        la, g, w = local[a[sel]], labels[b[sel]], wgt[sel]
        out += np.bincount(la, w, minlength=len(idx))[None]
        np.add.at(out, (g, la), -w)
    np.maximum(out, 0.0, out=out)  # rounding of the folded sums
    both = free[p] & free[q]
    return out, labels[idx].copy(), local[p[both]], local[q[both]], wgt[both], idx


def motion_data_cost(residuals: np.ndarray, *, threshold: float = 1.0) -> np.ndarray:
    """Truncated quadratic flow cost ``min(r^2, threshold^2) / threshold^2`` in [0, 1].

    Unknown (NaN) residuals cost 1 for every label, so the prior decides.

    Parameters
    ----------
    residuals : ndarray of shape (L, H, W)
        Flow residual of each pixel under each layer's motion (pixels).
    threshold : float, default 1.0

    Returns
    -------
    ndarray of shape (L, H, W), float64
    """
    r = np.asarray(residuals, np.float64)
    t2 = check_positive(threshold, "threshold") ** 2
    out = np.minimum(np.where(np.isfinite(r), r * r, t2), t2) / t2
    return out


def color_data_cost(
    image: np.ndarray,
    labels: np.ndarray,
    num_labels: int,
    *,
    bins: int = 12,
    sigma: float = 1.0,
    max_cost: float = 10.0,
) -> np.ndarray:
    """Negative log-likelihood of each pixel's colour under a histogram of each layer.

    For every layer l a colour histogram with ``bins`` bins per channel is built
    from the pixels with ``labels == l``, smoothed by a Gaussian of `sigma` bins
    and normalised; the cost is ``-log p(I(p) | l) + log max_l p(I(p) | l)``,
    clipped to `max_cost`, the appearance term of GrabCut-style segmentation.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3)
    labels : ndarray of shape (H, W), int
        Current labels (negative = unlabelled, not used).
    num_labels : int
    bins : int, default 12
    sigma : float, default 1.0
    max_cost : float, default 10.0

    Returns
    -------
    ndarray of shape (L, H, W), float64
    """
    from scipy import ndimage

    img = check_image(image, "image")
    if img.ndim == 2:
        img = img[..., None]
    h, w, ch = img.shape
    q = np.clip((img * bins).astype(np.int64), 0, bins - 1)
    code = np.zeros((h, w), np.int64)
    for c in range(ch):
        code = code * bins + q[..., c]
    size = bins**ch
    lab = np.asarray(labels)
    logp = np.empty((num_labels, h * w))
    flat_code = code.ravel()
    for k in range(num_labels):
        hist = np.bincount(flat_code[lab.ravel() == k], minlength=size).astype(np.float64)
        hist = ndimage.gaussian_filter(hist.reshape((bins,) * ch), sigma, mode="constant")
        hist = hist.ravel() + 1e-3 / size
        hist /= hist.sum()
        logp[k] = np.log(hist[flat_code])
    cost = logp.max(axis=0, keepdims=True) - logp
    return np.minimum(cost, max_cost).reshape(num_labels, h, w)


def temporal_data_cost(propagated: np.ndarray, num_labels: int) -> np.ndarray:
    """Cost 1 for disagreeing with the labels propagated from the previous frame.

    Parameters
    ----------
    propagated : ndarray of shape (H, W), int
        Labels carried along the flow (negative = no prediction, cost 0).
    num_labels : int

    Returns
    -------
    ndarray of shape (L, H, W), float64
    """
    prop = np.asarray(propagated)
    out = np.zeros((num_labels, *prop.shape))
    known = prop >= 0
    for k in range(num_labels):
        out[k] = known & (prop != k)
    return out


def refine_labels(
    image: np.ndarray,
    residuals: np.ndarray,
    labels: np.ndarray,
    *,
    threshold: float = 1.0,
    smoothness: float = 1.0,
    color_weight: float = 0.3,
    propagated: np.ndarray | None = None,
    temporal_weight: float = 0.5,
    connectivity: int = 8,
    max_cycles: int = 3,
) -> ExpansionResult:
    """Refine a motion segmentation with a contrast-sensitive Potts MRF.

    The data term is ``motion_data_cost + color_weight * color_data_cost +
    temporal_weight * temporal_data_cost``; the colour histograms come from the
    initial `labels`. Minimised by `alpha_expansion` starting from `labels`
    (unlabelled pixels start at their cheapest label), so the returned energy
    is never above the initial one.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3)
    residuals : ndarray of shape (L, H, W)
        Flow residuals of every layer's motion.
    labels : ndarray of shape (H, W), int
        Initial labels in [-1, L).
    threshold : float, default 1.0
        Truncation of the flow residual (pixels).
    smoothness : float, default 1.0
        lambda of the Potts term.
    color_weight : float, default 0.3
    propagated : ndarray of shape (H, W), optional
        Labels propagated from the previous frame (see `motion4d.segment.temporal`).
    temporal_weight : float, default 0.5
    connectivity : {4, 8}, default 8
    max_cycles : int, default 3

    Returns
    -------
    ExpansionResult
    """
    res = np.asarray(residuals)
    num = len(res)
    lab = np.asarray(labels)
    if res.ndim != 3 or lab.shape != res.shape[1:]:
        raise ValueError(
            f"labels must have the (H, W) of residuals {res.shape[1:]}; got {lab.shape}"
        )
    cost = motion_data_cost(res, threshold=threshold)
    if color_weight > 0:
        cost = cost + color_weight * color_data_cost(image, lab, num)
    if propagated is not None and temporal_weight > 0:
        cost = cost + temporal_weight * temporal_data_cost(propagated, num)
    init = np.where(lab >= 0, lab, np.argmin(cost, axis=0))
    pairwise = contrast_weights(image, connectivity=connectivity)
    return alpha_expansion(
        cost, pairwise, smoothness=smoothness, labels=init, max_cycles=max_cycles
    )


def grabcut_weights(image: np.ndarray) -> PairwiseWeights:
    """GrabCut's contrast-sensitive weights ``exp(-beta |I(p) - I(q)|^2) / |p - q|`` [5]_.

    ``beta = 1 / (2 <|I(p) - I(q)|^2>)`` over the 8-connected neighbours, and
    diagonal edges are divided by their length sqrt(2), the choice of Rother,
    Kolmogorov and Blake, with which their smoothness weight 50 applies to
    data terms in nats.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3)

    Returns
    -------
    PairwiseWeights

    References
    ----------
    .. [5] C. Rother, V. Kolmogorov, A. Blake, "GrabCut: interactive foreground
       extraction using iterated graph cuts", SIGGRAPH 2004.
    """
    pw = contrast_weights(image, c1=1e12, connectivity=8)
    img = check_image(image, "image").astype(np.float64)
    if img.ndim == 2:
        img = img[..., None]
    # contrast_weights used c2 = 2 <d^2>, i.e. beta = 1 / c2; only rescale by the length
    weights = tuple(
        w / np.hypot(dy, dx) for w, (dy, dx) in zip(pw.weights, pw.offsets, strict=True)
    )
    return PairwiseWeights(pw.offsets, weights)


_GMM_BINS = 32


def _sample_layer_pixels(
    labels: np.ndarray, k: int, counts: np.ndarray, size: int, gen: np.random.Generator
) -> np.ndarray:
    """``gen.choice(pixels, size, replace=False)`` of the flat indices of layer `k`.

    `pixels` are the flat indices of the pixels labelled `k` in frame order, `counts`
    their number in each frame. The draw is made on their ranks and mapped to indices
    a frame at a time, so the video's list of indices (4-8 bytes a pixel) is never built;
    the sample is the same as that of the list.
    """
    ranks = gen.choice(int(counts.sum()), size, replace=False)
    order = np.argsort(ranks, kind="stable")
    sorted_ranks = ranks[order]
    starts = np.concatenate([[0], np.cumsum(counts)])
    out = np.empty(size, np.int64)
    npix = labels[0].size
    lo = 0
    for t in range(len(labels)):
        hi = int(np.searchsorted(sorted_ranks, starts[t + 1]))
        if hi > lo:
            where = np.flatnonzero(labels[t] == k)
            out[order[lo:hi]] = where[sorted_ranks[lo:hi] - starts[t]] + t * npix
        lo = hi
    return out


def gmm_color_cost(
    frames: np.ndarray,
    labels: np.ndarray,
    num_labels: int,
    *,
    num_components: int = 5,
    max_samples: int = 20000,
    max_cost: float = 30.0,
    rng: int | np.random.Generator | None = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Negative log-likelihood of each pixel's colour under a GMM of each layer [5]_.

    One Gaussian mixture (full covariances, scikit-learn EM) per layer is fitted
    to at most `max_samples` pixels of that layer drawn over all the frames (an
    appearance model per video, as in Papazoglou & Ferrari [6]_); the densities
    are evaluated once on a 32^3 colour lattice, which each pixel's colour code
    indexes. Costs are shifted so the best layer of each colour costs 0, and
    clipped. The cost of layer l at pixel (t, y, x) is ``table[l, codes[t, y, x]]``:
    the video's costs are looked up a frame at a time, never held for every layer
    and frame at once.

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3), float in [0, 1]
        float32 or float16; converted one frame at a time.
    labels : ndarray of shape (T, H, W), int
        Current labels (negative = not used).
    num_labels : int
    num_components : int, default 5
    max_samples : int, default 20000
    max_cost : float, default 30.0
    rng : int or numpy.random.Generator, optional

    Returns
    -------
    table : ndarray of shape (L, 32**3), float32
        Costs in nats of each colour code; a layer with fewer pixels than
        components gets the uniform cost 0.
    codes : ndarray of shape (T, H, W), uint16
        The colour code of each pixel.

    References
    ----------
    .. [6] A. Papazoglou, V. Ferrari, "Fast object segmentation in unconstrained
       video", ICCV 2013.
    """
    from sklearn.mixture import GaussianMixture

    lab = np.asarray(labels)
    gen = np.random.default_rng(rng)
    b = _GMM_BINS
    codes = np.empty(lab.shape, np.min_scalar_type(b**3 - 1))
    for t in range(len(lab)):
        q = np.clip((np.asarray(frames[t], np.float32) * b).astype(np.int32), 0, b - 1)
        codes[t] = (q[..., 0] * b + q[..., 1]) * b + q[..., 2]
    grid = np.stack(np.meshgrid(*[np.arange(b)] * 3, indexing="ij"), -1).reshape(-1, 3)
    centres = (grid + 0.5) / b
    flat = np.asarray(frames).reshape(-1, 3)
    nll = np.zeros((num_labels, b**3))
    for k in range(num_labels):
        counts = np.array([np.count_nonzero(f == k) for f in lab])
        if counts.sum() < 10 * num_components:
            continue
        idx = _sample_layer_pixels(lab, k, counts, min(int(counts.sum()), max_samples), gen)
        gmm = GaussianMixture(
            num_components,
            covariance_type="full",
            reg_covar=1e-3,
            random_state=int(gen.integers(2**31)),
        ).fit(flat[idx].astype(np.float32))
        nll[k] = -gmm.score_samples(centres)
    nll -= nll.min(axis=0, keepdims=True)
    return np.minimum(nll, max_cost).astype(np.float32), codes
