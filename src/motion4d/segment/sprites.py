"""Layered sprites: appearance, mask and per-frame transform of each layer, fitted by EM.

The generative model of flexible sprites (Jojic & Frey [1]_, after the layers of
Wang & Adelson [2]_): layer l has an appearance s_l and an opacity mask m_l in
[0, 1] on a reference canvas (frame-0 coordinates plus a margin), and a
transform T_{l,t} (3 x 3) from the canvas to frame t. Frame t is composed
back to front,

    I_t(x) = sum_l v_{l,t}(x) s_l(T_{l,t}^{-1} x),
    v_{l,t} = a_{l,t} prod_{k in front of l} (1 - a_{k,t}),   a_{l,t} = m_l(T_{l,t}^{-1} x),

with Gaussian pixel noise of variance sigma^2; the background layer is opaque.
`fit_sprites` alternates, as the EM algorithm of [1]_ with the transforms held
fixed: an E-step computing for every pixel of every frame the posterior
responsibility of each layer, ``r_l ~ v_l N(I_t; s_l, sigma^2)``, and an M-step
warping the frames and responsibilities back to the canvas to re-estimate the
appearances (responsibility-weighted means; a canvas pixel that the model shows
but that no frame gives to its layer takes the visibility-weighted mean, so an
unobserved hole cannot win the E-step for ever), the masks (how often a layer is
responsible where the layers in front of it let it show) and sigma. The depth
order of the foreground layers is the one (over all orders, for up to four
foreground layers) whose model reconstructs the video best.

The EM raises the mixture likelihood, not the squared error of the composed
video (the mixture's mean, what a coder predicts with): on real video, whose
motion layers bleed over their boundaries, that error rose with every EM
iteration (realshort.mp4: RMSE 0.041, 0.043, 0.044) while the likelihood rose.
`fit_sprites` therefore keeps the EM iterate whose composed video is closest
(masks thresholded at 0.5: the masks of the model are binary, as a coder
transmits them) and then lowers that error directly, by block-coordinate descent
over the appearances in the hard-occlusion limit of the model (sigma -> 0, the
layers of [2]_): each layer's appearance, the others held fixed, takes its
least-squares value on the canvas, a weighted mosaic of the frames aligned by
its transforms [3]_; a step that would raise the error (bilinear warps make the
canvas minimiser approximate) is not taken. The masks are not re-estimated by
that descent: a mask chosen for the error alone grows where a layer explains a
few pixels slightly better, and every canvas pixel it shows is texture that a
coder must transmit (on realshort.mp4 such a step cut the RMSE further but
grew the coded textures by a third). The reported RMSE
(`SpriteModel.rmse`) never rises.

The transforms come from `layer_transforms`, which fits each layer's affine
motion to the flow on its support in every frame and composes them.

References
----------
.. [1] N. Jojic, B. J. Frey, "Learning flexible sprites in video layers", CVPR 2001.
.. [2] J. Y. A. Wang, E. H. Adelson, "Representing moving images with layers",
   IEEE Transactions on Image Processing 3(5), 1994.
.. [3] M. Irani, P. Anandan, S. Hsu, "Mosaic based representations of video
   sequences and their applications", ICCV 1995.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from motion4d._validate import check_image
from motion4d.segment.motion_layers import fit_affine_flow

__all__ = ["SpriteModel", "canvas_visibility", "compose_sprites", "fit_sprites", "layer_transforms"]


@dataclass(frozen=True)
class SpriteModel:
    """A fitted layered sprite model.

    Attributes
    ----------
    appearances : ndarray of shape (L, Hc, Wc, 3), float32
        Appearance of each layer on the canvas.
    masks : ndarray of shape (L, Hc, Wc), float32
        Opacity of each layer, 0 or 1 (layer ``order[0]`` is opaque).
    transforms : ndarray of shape (L, T, 3, 3), float64
        Canvas to frame-t coordinates of each layer.
    order : tuple of int
        Layer ids back to front.
    margin : int
        Canvas margin: canvas point (cx, cy) is frame-0 point (cx - margin, cy - margin).
    sigma : float
        Pixel noise standard deviation (the final RMSE).
    rmse : list of float
        Reconstruction RMSE of the composed video, non-increasing: the initial model
        (masks thresholded at 0.5), the best EM iterate, then after each descent sweep.
    labels : ndarray of shape (T, H, W), int32
        Visible layer of every pixel.
    """

    appearances: np.ndarray
    masks: np.ndarray
    transforms: np.ndarray
    order: tuple
    margin: int
    sigma: float
    rmse: list
    labels: np.ndarray


def layer_transforms(labels: np.ndarray, flows: np.ndarray) -> np.ndarray:
    """Per-frame transforms of each layer from its flow, composed from frame 0.

    The affine motion M_{l,t} of layer l from frame t to t+1 is fitted by least
    squares to ``flows[t]`` on the pixels with ``labels[t] == l`` (the previous
    motion is kept when the layer is absent), and ``T_{l,t+1} = M_{l,t} T_{l,t}``
    with ``T_{l,0} = I``.

    Parameters
    ----------
    labels : ndarray of shape (T, H, W), int in [0, L)
    flows : ndarray of shape (T-1, H, W, 2)

    Returns
    -------
    ndarray of shape (L, T, 3, 3), float64
        Frame-0 to frame-t coordinates.
    """
    lab = np.asarray(labels)
    fl = np.asarray(flows)
    if lab.ndim != 3 or fl.shape != (len(lab) - 1, *lab.shape[1:], 2):
        raise ValueError(
            f"flows must have shape {(len(lab) - 1, *lab.shape[1:], 2)} for labels "
            f"{lab.shape}; got {fl.shape}"
        )
    num = int(lab.max()) + 1
    nt = len(lab)
    out = np.tile(np.eye(3), (num, nt, 1, 1))
    for layer in range(num):
        step = np.eye(3)
        for t in range(nt - 1):
            sel = lab[t] == layer
            if sel.sum() >= 20:
                m = fit_affine_flow(fl[t], sel)
                if m is not None:
                    step = m
            out[layer, t + 1] = step @ out[layer, t]
    return out


def _warp_to_frame(canvas_img, transform, margin, size):
    """Sample a canvas image at T^{-1} x for every frame pixel x (bilinear, 0 outside)."""
    import cv2

    shift = np.array([[1.0, 0.0, -margin], [0.0, 1.0, -margin], [0.0, 0.0, 1.0]])
    m = transform @ shift  # canvas -> frame
    return cv2.warpPerspective(
        canvas_img, m, (size[1], size[0]), flags=cv2.INTER_LINEAR, borderValue=0.0
    )


def _warp_to_canvas(frame_img, transform, margin, canvas_size):
    """Sample a frame image at T c for every canvas pixel c (0 outside)."""
    import cv2

    shift = np.array([[1.0, 0.0, -margin], [0.0, 1.0, -margin], [0.0, 0.0, 1.0]])
    m = transform @ shift
    return cv2.warpPerspective(
        frame_img,
        m,
        (canvas_size[1], canvas_size[0]),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderValue=0.0,
    )


def compose_sprites(
    appearances: np.ndarray,
    masks: np.ndarray,
    transforms: np.ndarray,
    order: tuple,
    margin: int,
    size: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray]:
    """Compose the frames of a sprite model back to front.

    Parameters
    ----------
    appearances, masks, transforms, order, margin
        See `SpriteModel`.
    size : (int, int)
        Frame (H, W).

    Returns
    -------
    frames : ndarray of shape (T, H, W, 3), float32
    visibility : ndarray of shape (L, T, H, W), float32
        v_{l,t}, the weight of each layer in each composed pixel.
    """
    frames, vis, _ = _compose(appearances, masks, transforms, order, margin, size)
    return frames, vis


def _compose(appearances, masks, transforms, order, margin, size):
    """`compose_sprites`, also returning the appearances warped to every frame (L, T, H, W, 3)."""
    warped = _warp_all(appearances, transforms, margin, size)
    frames, vis = _blend(_alphas(masks, transforms, order[0], margin, size), warped, order)
    return frames, vis, warped


def _warp_all(appearances, transforms, margin, size):
    """Appearances warped to every frame, (L, T, H, W, 3)."""
    num, nt = transforms.shape[:2]
    out = np.empty((num, nt, *size, 3), np.float32)
    for layer, t in np.ndindex(num, nt):
        out[layer, t] = _warp_to_frame(appearances[layer], transforms[layer, t], margin, size)
    return out


def _alphas(masks, transforms, back, margin, size):
    """Opacities warped to every frame, (L, T, H, W); layer `back` is opaque where it covers."""
    num, nt = transforms.shape[:2]
    out = np.empty((num, nt, *size), np.float32)
    for layer in range(num):
        for t in range(nt):
            a = _warp_to_frame(masks[layer], transforms[layer, t], margin, size)
            if layer == back:
                inside = _warp_to_frame(
                    np.ones(masks[layer].shape, np.float32), transforms[layer, t], margin, size
                )
                a = np.maximum(a, (inside > 0).astype(np.float32))
            out[layer, t] = np.clip(a, 0.0, 1.0)
    return out


def _blend(alphas, warped, order):
    """Composite front to back: frames (T, H, W, 3) and visibilities v_{l,t} (L, T, H, W)."""
    num, nt, h, w = alphas.shape
    frames = np.zeros((nt, h, w, 3), np.float32)
    vis = np.zeros((num, nt, h, w), np.float32)
    for t in range(nt):
        remaining = np.ones((h, w), np.float32)
        for layer in reversed(order):
            vis[layer, t] = alphas[layer, t] * remaining
            remaining = remaining * (1.0 - alphas[layer, t])
            frames[t] += vis[layer, t][..., None] * warped[layer, t]
    return frames, vis


def canvas_visibility(
    masks: np.ndarray,
    transforms: np.ndarray,
    order: tuple,
    margin: int,
    size: tuple[int, int],
) -> np.ndarray:
    """Canvas pixels of each layer that some composed frame shows.

    The region of a sprite that a coder must transmit (MPEG-4 Visual codes the
    sprite's texture only where its shape says it is seen): the visibility
    v_{l,t} of `compose_sprites` mapped back onto layer l's canvas, in any frame.

    Parameters
    ----------
    masks, transforms, order, margin
        See `SpriteModel`.
    size : (int, int)
        Frame (H, W).

    Returns
    -------
    ndarray of shape (L, Hc, Wc), bool
    """
    num, nt = transforms.shape[:2]
    csize = masks.shape[1:]
    app = np.zeros((num, *csize, 3), np.float32)
    _, vis = compose_sprites(app, masks, transforms, order, margin, size)
    out = np.zeros((num, *csize), bool)
    for layer in range(num):
        seen = np.zeros(csize, np.float32)
        for t in range(nt):
            seen = np.maximum(
                seen, _warp_to_canvas(vis[layer, t], transforms[layer, t], margin, csize)
            )
        out[layer] = seen > 1e-3
    return out


def _inside(transforms, margin, size, csize) -> np.ndarray:
    """Canvas pixels whose transformed position lies inside frame t, (L, T, Hc, Wc) bool."""
    ones = np.ones(size, np.float32)
    out = np.empty((*transforms.shape[:2], *csize), bool)
    for layer, t in np.ndindex(*transforms.shape[:2]):
        out[layer, t] = _warp_to_canvas(ones, transforms[layer, t], margin, csize) > 0.999
    return out


def _sq_dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared colour distance of two (H, W, 3) images, summed over the channels in order."""
    d = a - b
    d *= d
    return d[..., 0] + d[..., 1] + d[..., 2]


def _sse(frames: np.ndarray, video: np.ndarray) -> float:
    return float(np.sum((frames.astype(np.float64) - video) ** 2))


def _em(video, app, masks, transforms, order, margin, num_iter, sigma, inside):
    """EM iterations of the flexible-sprite mixture [1]_, transforms fixed.

    Each iteration raises the mixture likelihood ``sum log sum_l v_l N(I; s_l, sigma^2)``;
    the squared error of the composed video (the mixture's mean, what a coder
    predicts with) need not fall with it. Returns the RMSE of the start's composed
    video (masks thresholded at 0.5), then that RMSE, the appearances and the
    thresholded masks of the iterate (the start included) that has the smallest.
    `inside` is `_inside` of the transforms. The appearances warped to the frames
    serve the composition, the E-step and the noise estimate of one model, so they
    are warped once per M-step.
    """
    nt, h, w = video.shape[:3]
    num = len(app)
    csize = masks.shape[1:]
    best = None
    warped = _warp_all(app, transforms, margin, (h, w))
    for it in range(num_iter + 1):
        hard = (masks >= 0.5).astype(np.float32)
        composed, _ = _blend(_alphas(hard, transforms, order[0], margin, (h, w)), warped, order)
        rmse = float(np.sqrt(_sse(composed, video) / video.size))
        if it == 0:
            start = rmse
        if best is None or rmse < best[0]:
            best = (rmse, app.copy(), hard)
        if it == num_iter:
            break
        composed, vis = _blend(_alphas(masks, transforms, order[0], margin, (h, w)), warped, order)
        # E-step: responsibilities r_l ~ v_l N(I; s_l, sigma^2)
        logr = np.empty((num, nt, h, w), np.float64)
        for layer in range(num):
            for t in range(nt):
                d2 = _sq_dist(video[t], warped[layer, t])
                logr[layer, t] = np.log(np.maximum(vis[layer, t], 1e-6)) - d2 / (2 * sigma**2)
        logr -= logr.max(axis=0, keepdims=True)
        resp = np.exp(logr)
        resp /= resp.sum(axis=0, keepdims=True)
        # M-step on the canvas
        err = 0.0
        for layer in range(num):
            num_app = np.zeros((*csize, 3), np.float64)
            den = np.zeros(csize, np.float64)
            num_vis = np.zeros((*csize, 3), np.float64)
            den_vis = np.zeros(csize, np.float64)
            shown = np.zeros(csize, np.float64)
            front = order[order.index(layer) + 1 :]
            for t in range(nt):
                r = resp[layer, t].astype(np.float32)
                rc = _warp_to_canvas(r, transforms[layer, t], margin, csize) * inside[layer, t]
                vc = (
                    _warp_to_canvas(vis[layer, t], transforms[layer, t], margin, csize)
                    * inside[layer, t]
                )
                frame = _warp_to_canvas(video[t], transforms[layer, t], margin, csize)
                num_app += rc[..., None] * frame
                den += rc
                num_vis += vc[..., None] * frame
                den_vis += vc
                if layer != order[0]:  # the opaque back layer's mask is not re-estimated
                    free = np.ones((h, w), np.float32)
                    for k in front:
                        free = free - resp[k, t].astype(np.float32)
                    free = np.clip(free, 0.0, 1.0)
                    shown += (
                        _warp_to_canvas(free, transforms[layer, t], margin, csize)
                        * inside[layer, t]
                    )
            seen = den > 1e-3
            app[layer][seen] = (num_app[seen] / den[seen][:, None]).astype(np.float32)
            # shown but never responsible: the visibility-weighted mean of the frames
            hole = ~seen & (den_vis > 1e-3)
            app[layer][hole] = (num_vis[hole] / den_vis[hole][:, None]).astype(np.float32)
            if layer != order[0]:
                masks[layer] = np.where(
                    shown > 1e-3, np.clip(den / np.maximum(shown, 1e-3), 0.0, 1.0), 0.0
                ).astype(np.float32)
        for layer in range(num):
            for t in range(nt):
                warped[layer, t] = _warp_to_frame(app[layer], transforms[layer, t], margin, (h, w))
                err += float(np.sum(resp[layer, t] * _sq_dist(video[t], warped[layer, t])))
        sigma = float(np.sqrt(max(err / (nt * h * w * 3), 1e-8)))
    return start, *best


def _descend(video, app, masks, transforms, order, margin, num_iter, inside):
    """Block-coordinate descent of the composed video's squared error over the appearances.

    Masks and transforms fixed. One iteration updates every appearance, one layer at
    a time (Gauss-Seidel), by the minimiser of the squared error of the composed video
    with the other layers held fixed (least squares pixel by pixel on the canvas, the
    warps treated as one-to-one); a step whose composed error is larger (bilinear
    warps make the canvas minimiser approximate) is not taken, so the error never
    rises. Returns the appearances, the RMSE history (the start, then after each
    iteration) and the visible layer of every pixel.
    """
    nt, h, w = video.shape[:3]
    size = (h, w)
    csize = masks.shape[1:]
    warped = _warp_all(app, transforms, margin, size)
    frames, vis = _blend(_alphas(masks, transforms, order[0], margin, size), warped, order)
    err = _sse(frames, video)
    history = [float(np.sqrt(err / video.size))]
    for _ in range(num_iter):
        for layer in order:
            # appearance: s_l = sum_t v (I - F + v s_l) / sum_t v^2, mapped to the canvas
            num_app = np.zeros((*csize, 3), np.float64)
            den = np.zeros(csize, np.float64)
            for t in range(nt):
                v = vis[layer, t]
                target = v[..., None] * (video[t] - frames[t] + v[..., None] * warped[layer, t])
                keep = inside[layer, t]
                num_app += (
                    _warp_to_canvas(target, transforms[layer, t], margin, csize) * keep[..., None]
                )
                den += _warp_to_canvas(v * v, transforms[layer, t], margin, csize) * keep
            ok = den > 1e-3
            if not ok.any():
                continue
            cand = app[layer].copy()
            cand[ok] = (num_app[ok] / den[ok][:, None]).astype(np.float32)
            new_warped = _warp_all(cand[None], transforms[layer : layer + 1], margin, size)[0]
            new_frames = frames + vis[layer][..., None] * (new_warped - warped[layer])
            new_err = _sse(new_frames, video)
            if new_err <= err:
                app[layer], warped[layer], frames, err = cand, new_warped, new_frames, new_err
        history.append(float(np.sqrt(err / video.size)))
    return app, history, np.argmax(vis, axis=0).astype(np.int32)


def fit_sprites(
    frames: np.ndarray,
    labels: np.ndarray,
    flows: np.ndarray,
    *,
    num_iter: int = 5,
    margin: int = 16,
    sigma: float = 0.05,
    transforms: np.ndarray | None = None,
) -> SpriteModel:
    """Fit a layered sprite model to a segmented video by EM [1]_.

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3) or (T, H, W)
        The video (uint8 or float in [0, 1]).
    labels : ndarray of shape (T, H, W), int
        Initial segmentation, layers 0..L-1 (0 = background), -1 ignored.
    flows : ndarray of shape (T-1, H, W, 2)
        Flow between consecutive frames (for `layer_transforms`).
    num_iter : int, default 5
        EM iterations, then as many descent sweeps.
    margin : int, default 16
        Canvas margin around frame 0 (pixels), for content that moves in.
    sigma : float, default 0.05
        Initial pixel noise standard deviation of the EM.
    transforms : ndarray of shape (L, T, 3, 3), optional
        Known layer transforms (frame 0 to frame t); estimated by default.

    Returns
    -------
    SpriteModel
        ``rmse`` never rises: the fit is never worse than its initialisation.
    """
    video = np.stack([check_image(f, "frames") for f in np.asarray(frames)])
    if video.ndim == 3:
        video = np.repeat(video[..., None], 3, axis=3)
    lab = np.asarray(labels)
    if lab.shape != video.shape[:3]:
        raise ValueError(f"labels must have shape {video.shape[:3]}; got {lab.shape}")
    if lab.max() < 0:
        raise ValueError("labels holds no labelled pixel")
    nt, h, w = video.shape[:3]
    tr = (
        layer_transforms(np.maximum(lab, 0), flows)
        if transforms is None
        else np.asarray(transforms, np.float64)
    )
    num = tr.shape[0]
    if tr.shape != (num, nt, 3, 3) or num < int(lab.max()) + 1:
        raise ValueError(f"transforms must have shape ({int(lab.max()) + 1}, {nt}, 3, 3)")
    margin = int(margin)
    csize = (h + 2 * margin, w + 2 * margin)
    app = np.zeros((num, *csize, 3), np.float32)
    masks = np.zeros((num, *csize), np.float32)
    inside = _inside(tr, margin, (h, w), csize)
    for layer in range(num):
        acc = np.zeros((*csize, 3), np.float64)
        cnt = np.zeros(csize, np.float64)
        seen = np.zeros(csize, np.float64)
        for t in range(nt):
            sel = (lab[t] == layer).astype(np.float32)
            s = _warp_to_canvas(sel, tr[layer, t], margin, csize)
            acc += s[..., None] * _warp_to_canvas(video[t], tr[layer, t], margin, csize)
            cnt += s
            seen += inside[layer, t]
        ok = cnt > 1e-3
        app[layer][ok] = (acc[ok] / cnt[ok][:, None]).astype(np.float32)
        masks[layer] = np.where(seen > 0, cnt / np.maximum(seen, 1), 0.0).astype(np.float32)
    masks[0] = 1.0
    fg = list(range(1, num))
    orders = (
        [tuple([0, *p]) for p in itertools.permutations(fg)]
        if len(fg) <= 4
        else [tuple([0, *sorted(fg, key=lambda k: masks[k].sum(), reverse=True)])]
    )
    best = None
    for order in orders:
        cand = _em(video, app.copy(), masks.copy(), tr, order, margin, 1, sigma, inside)
        if best is None or cand[1] < best[0]:
            best = (cand[1], order)
    order = best[1]
    start, _, app, masks = _em(video, app, masks, tr, order, margin, int(num_iter), sigma, inside)
    app, history, labels_out = _descend(video, app, masks, tr, order, margin, int(num_iter), inside)
    history = [start, *history]
    return SpriteModel(app, masks, tr, order, margin, history[-1], history, labels_out)
