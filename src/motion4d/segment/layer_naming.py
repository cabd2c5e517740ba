"""Naming the layers of a segmented video: the background rule, object order, `select_objects`.

The background is the layer with the most pixels on the frame border (`background_label`,
the one rule every method and the driver use); the other layers are numbered 1, 2, ... by
decreasing area (`name_layers`). `select_objects` keeps the background and the most
object-like layers and merges the others into the background.
"""

from __future__ import annotations

import numpy as np

from motion4d.segment.motion_layers import fit_homography_flow, motion_residuals

__all__ = ["background_label", "border_band", "layer_counts", "name_layers", "select_objects"]


def layer_counts(labels: np.ndarray) -> np.ndarray:
    """Pixels of every layer id in every frame, counted a frame at a time.

    Parameters
    ----------
    labels : ndarray of shape (H, W) or (T, H, W), int
        Layer ids, negative = unlabelled.

    Returns
    -------
    ndarray of shape (T, M), int64
        ``counts[t, i]``: pixels of id ``i`` in frame ``t`` (M = largest id + 1; 0 when
        no pixel is labelled). No temporary larger than one frame is made, so a long
        video costs no more than its label maps.
    """
    lab = np.asarray(labels)
    lab = lab.reshape(-1, *lab.shape[-2:])
    top = max((int(f.max()) for f in lab), default=-1)
    return np.stack([np.bincount(f[f >= 0], minlength=top + 1) for f in lab])


def background_label(labels: np.ndarray) -> int:
    """Id of the background: the layer with the most pixels on the frame border.

    Border pixels are counted over every frame; a tie goes to the larger layer.

    Parameters
    ----------
    labels : ndarray of shape (H, W) or (T, H, W), int
        Layer ids, -1 = unlabelled.

    Returns
    -------
    int
        The background's id, or -1 when no pixel is labelled.
    """
    lab = np.asarray(labels)
    lab = lab.reshape(-1, *lab.shape[-2:])
    total = layer_counts(lab).sum(axis=0)
    ids = np.flatnonzero(total)
    if len(ids) == 0:
        return -1
    border = np.concatenate(
        [lab[:, 0, :], lab[:, -1, :], lab[:, 1:-1, 0], lab[:, 1:-1, -1]], axis=1
    ).ravel()
    border_count = np.bincount(border[border >= 0], minlength=len(total))[ids]
    area = total[ids]
    return int(ids[np.argmax(border_count + area / (area.sum() + 1.0))])


def name_layers(labels: np.ndarray) -> np.ndarray:
    """Background (`background_label`) becomes 0, the others 1.. by decreasing area.

    Parameters
    ----------
    labels : ndarray of shape (T, H, W), int
        Layer ids, -1 = unlabelled.

    Returns
    -------
    ndarray of shape (T, H, W), int32
    """
    total = layer_counts(labels).sum(axis=0)
    ids = np.flatnonzero(total)
    if len(ids) == 0:
        return labels.astype(np.int32)
    bg = background_label(labels)
    area = total[ids]
    rest = [ids[i] for i in np.argsort(-area, kind="stable") if ids[i] != bg]
    lut = np.full(len(total) + 1, -1, np.int32)  # lut[old + 1]; -1 stays unlabelled
    lut[bg + 1] = 0
    lut[np.asarray(rest, np.int64) + 1] = np.arange(1, len(rest) + 1)
    out = np.empty(labels.shape, np.int32)
    frames = out.reshape(-1, *labels.shape[-2:])  # a view: filled a frame at a time
    for t, frame in enumerate(labels.reshape(frames.shape)):
        frames[t] = lut[np.maximum(frame, -1) + 1]
    return out


def border_band(shape: tuple[int, int], fraction: float = 0.05) -> np.ndarray:
    """Mask of the frame's border band, `fraction` of the shorter side wide (>= 1 pixel)."""
    h, w = shape
    b = max(1, round(fraction * min(h, w)))
    band = np.zeros((h, w), bool)
    band[:b] = band[-b:] = True
    band[:, :b] = band[:, -b:] = True
    return band


def select_objects(labels: np.ndarray, motion: np.ndarray, num_layers: int) -> np.ndarray:
    """Keep the background and the ``num_layers - 1`` most object-like layers.

    The background is named by `background_label` (most border pixels). Every
    other layer scores ``contrast * persistence * max(0, 1 - border)``:
    `contrast` is the median distance (pixels) between its flow and the flow the
    background's motion (a homography fitted to the background's flow in each
    frame) predicts on it, `persistence` the fraction of frames it appears in,
    and `border` how concentrated it is in the frame's border band relative to
    a layer spread uniformly (1). Camera-induced layers (parallax, reflections,
    surfaces split off the background) move nearly like the background or hug
    the frame border; independently moving objects do neither. The other layers
    join the background.

    Parameters
    ----------
    labels : ndarray of shape (T, H, W), int
        Layers with identities consistent over time (-1 = unlabelled).
    motion : ndarray of shape (T, H, W, 2)
        Flow of every frame.
    num_layers : int
        Layers to keep, background included.

    Returns
    -------
    ndarray of shape (T, H, W), int32
        The same ids, with the dropped layers set to the background id.
    """
    named = name_layers(labels)
    ids = np.unique(named[named > 0])
    if len(ids) <= num_layers - 1:
        return labels.astype(np.int32)
    nt = len(labels)
    band = border_band(labels.shape[1:])
    band_frac = band.mean()
    contrast = {int(i): [] for i in ids}
    bg_models = []
    for t in range(nt):
        m = fit_homography_flow(motion[t], named[t] == 0)
        bg_models.append(m)
        if m is None:
            continue
        res = motion_residuals(motion[t], m[None])[0]
        for i in ids:
            sel = named[t] == i
            if sel.any():
                contrast[int(i)].append(float(np.nanmedian(res[sel])))
    scores = {}
    for i in ids:
        sel = named == i
        frames_in = sel.any(axis=(1, 2)).mean()
        border = (sel & band[None]).sum() / max(sel.sum(), 1) / band_frac
        c = float(np.median(contrast[int(i)])) if contrast[int(i)] else 0.0
        scores[int(i)] = c * frames_in * max(0.0, 1.0 - border)
    keep = sorted(scores, key=scores.get, reverse=True)[: num_layers - 1]
    out = named.copy()
    out[(named > 0) & ~np.isin(named, keep)] = 0
    return out
