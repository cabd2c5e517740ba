"""Naming the layers of a segmented video: the background rule, object order, `select_objects`.

The background is the layer with the most pixels on the frame border (`background_label`,
the one rule every method and the driver use); the other layers are numbered 1, 2, ... by
decreasing area (`name_layers`). `select_objects` keeps the background and the most
object-like layers and merges the others into the background.
"""

from __future__ import annotations

import numpy as np

from motion4d.segment.motion_layers import fit_homography_flow, motion_residuals

__all__ = ["background_label", "border_band", "name_layers", "select_objects"]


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
    ids = np.unique(lab[lab >= 0])
    if len(ids) == 0:
        return -1
    border = np.concatenate(
        [lab[:, 0, :], lab[:, -1, :], lab[:, 1:-1, 0], lab[:, 1:-1, -1]], axis=1
    ).ravel()
    border_count = np.array([np.count_nonzero(border == i) for i in ids])
    area = np.array([np.count_nonzero(lab == i) for i in ids])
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
    ids = np.unique(labels[labels >= 0])
    if len(ids) == 0:
        return labels.astype(np.int32)
    bg = background_label(labels)
    area = np.array([np.count_nonzero(labels == i) for i in ids])
    rest = [ids[i] for i in np.argsort(-area, kind="stable") if ids[i] != bg]
    lut = {bg: 0}
    lut.update({int(i): n + 1 for n, i in enumerate(rest)})
    out = np.full(labels.shape, -1, np.int32)
    for old, new in lut.items():
        out[labels == old] = new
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
