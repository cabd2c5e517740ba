"""Videos with known object placements: ground truth for object retrieval.

Shots of a panning textured background; in each shot a known subset of
textured objects moves across it (translation and a per-shot scale). The frames
where each object appears, its box in each of them, and a query image of every
object (over a background seen nowhere in the video) come with the video.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion4d.synth.textures import make_texture

__all__ = ["ObjectVideo", "make_object_video"]


@dataclass(frozen=True)
class ObjectVideo:
    """A rendered video with object placements.

    Attributes
    ----------
    frames : ndarray of shape (T, H, W, 3), float32 in [0, 1]
    present : ndarray of shape (T, K), bool
        Object k is visible in frame t.
    boxes : ndarray of shape (T, K, 4), float64
        (x, y, w, h) of each object, NaN where absent.
    queries : ndarray of shape (K, H, W, 3), float32
        One image of each object over an unseen background.
    query_boxes : ndarray of shape (K, 4), float64
        (x, y, w, h) of the object in its query image.
    shots : ndarray of shape (T,), int64
        Shot of every frame.
    """

    frames: np.ndarray
    present: np.ndarray
    boxes: np.ndarray
    queries: np.ndarray
    query_boxes: np.ndarray
    shots: np.ndarray


def _paste(image, texture, x, y, scale):
    """Composite `texture` scaled by `scale` with its top-left corner at (x, y)."""
    import cv2

    h, w = image.shape[:2]
    m = np.array([[scale, 0.0, x], [0.0, scale, y]])
    warped = cv2.warpAffine(texture, m, (w, h), flags=cv2.INTER_CUBIC)
    alpha = cv2.warpAffine(np.ones(texture.shape[:2], np.float32), m, (w, h))
    return image * (1.0 - alpha[..., None]) + warped * alpha[..., None]


def _blobs(gen, height, width):
    """Piecewise-smooth texture: random ellipses and rectangles over band-limited noise.

    Such blobs are what maximally stable extremal regions and SIFT find in real
    images; pure band-limited noise has almost none.
    """
    import cv2

    img = (0.6 + 0.4 * make_texture(height, width, rng=gen)).astype(np.float32)
    img *= gen.uniform(0.3, 0.9, 3).astype(np.float32)
    count = max(4, int(height * width / 250))
    for _ in range(count):
        colour = tuple(float(c) for c in gen.uniform(0.0, 1.0, 3))
        cx, cy = int(gen.integers(0, width)), int(gen.integers(0, height))
        a, b = int(gen.integers(3, 12)), int(gen.integers(3, 12))
        if gen.random() < 0.5:
            cv2.ellipse(img, (cx, cy), (a, b), float(gen.uniform(0, 180)), 0, 360, colour, -1)
        else:
            cv2.rectangle(img, (cx - a, cy - b), (cx + a, cy + b), colour, -1)
    return cv2.GaussianBlur(img, (0, 0), 0.8)


def _background(gen, height, width, margin):
    return _blobs(gen, height + 2 * margin, width + 2 * margin)


def make_object_video(
    *,
    height: int = 144,
    width: int = 192,
    num_objects: int = 3,
    num_shots: int = 6,
    shot_length: int = 5,
    object_size: int = 64,
    rng: int | np.random.Generator | None = 0,
) -> ObjectVideo:
    """Render shots with known objects (see the module notes).

    Every object appears in at least one shot and at least one shot is empty
    (when ``num_shots > num_objects``).

    Parameters
    ----------
    height, width : int
        Frame size.
    num_objects : int
    num_shots, shot_length : int
        Number of shots and frames per shot.
    object_size : int
        Object side (pixels) at scale 1.
    rng : int, Generator or None

    Returns
    -------
    ObjectVideo
    """
    import cv2

    if object_size * 1.3 + 8 > min(height, width):
        raise ValueError(f"object_size {object_size} does not fit {width}x{height} frames")
    gen = np.random.default_rng(rng)
    textures = [_blobs(gen, object_size, object_size) for _ in range(num_objects)]
    subsets = [[k] for k in range(num_objects)]
    while len(subsets) < num_shots:
        subsets.append(sorted(gen.choice(num_objects, gen.integers(0, 3), replace=False).tolist()))
    if num_shots > num_objects:
        subsets[-1] = []
    subsets = [subsets[i] for i in gen.permutation(num_shots)] if num_shots else []
    margin = 3 * shot_length
    frames, present, boxes, shots = [], [], [], []
    for s, subset in enumerate(subsets[:num_shots]):
        bg = _background(gen, height, width, margin)
        pan = gen.uniform(-2.0, 2.0, 2)
        motion = {
            k: (
                gen.uniform(0, width - 1.3 * object_size - 2 * shot_length),
                gen.uniform(0, height - 1.3 * object_size - 2 * shot_length),
                gen.uniform(-1.5, 1.5, 2),
                gen.uniform(0.85, 1.15),
            )
            for k in subset
        }
        for t in range(shot_length):
            shift = np.array([[1.0, 0.0, -margin - pan[0] * t], [0.0, 1.0, -margin - pan[1] * t]])
            img = cv2.warpAffine(bg, shift, (width, height), flags=cv2.INTER_CUBIC)
            row = np.zeros(num_objects, bool)
            box = np.full((num_objects, 4), np.nan)
            for k, (x0, y0, vel, scale) in motion.items():
                x, y = x0 + abs(vel[0]) * t, y0 + abs(vel[1]) * t
                img = _paste(img, textures[k], x, y, scale)
                row[k] = True
                box[k] = (x, y, object_size * scale, object_size * scale)
            frames.append(np.clip(img, 0.0, 1.0))
            present.append(row)
            boxes.append(box)
            shots.append(s)
    queries, qboxes = [], []
    for k in range(num_objects):
        bg = _background(gen, height, width, 0)
        x = gen.uniform(0, width - object_size)
        y = gen.uniform(0, height - object_size)
        queries.append(np.clip(_paste(bg, textures[k], x, y, 1.0), 0.0, 1.0))
        qboxes.append((x, y, float(object_size), float(object_size)))
    return ObjectVideo(
        np.stack(frames).astype(np.float32),
        np.stack(present),
        np.stack(boxes),
        np.stack(queries).astype(np.float32),
        np.array(qboxes, np.float64),
        np.array(shots, np.int64),
    )
