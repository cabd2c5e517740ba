"""Shaky hand-held videos with known camera jitter and an independently moving object.

A planar textured world is seen by a camera whose pose at frame t is the similarity
``C_t = T(pan * t) J_t``: a smooth pan composed with i.i.d. jitter ``J_t`` (a rotation
about the frame centre by ``N(0, rotation_jitter)`` degrees and a shift of
``N(0, shift_jitter)`` pixels per axis). ``C_t`` maps pixel coordinates of frame t to
world coordinates, so the true inter-frame motion (frame t to frame t-1) is
``C_{t-1}^{-1} C_t`` and the jitter-free path is ``T(pan * t)``. An optional textured
rectangle moves over the world at its own velocity: it must be rejected as an outlier by
a stabilizer and is the object to delete for object removal, whose background behind it
is known exactly (`ShakyVideo.background`).

Frames are rendered on demand (bilinear inverse mapping), so long videos are streamed
without holding them in memory.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from motion4d.synth.textures import make_texture

__all__ = ["ShakyVideo", "make_shaky_video"]


def _similarity(angle_deg: float, tx: float, ty: float, cx: float, cy: float) -> np.ndarray:
    a = np.deg2rad(angle_deg)
    c, s = np.cos(a), np.sin(a)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    to_c = np.array([[1.0, 0.0, -cx], [0.0, 1.0, -cy], [0.0, 0.0, 1.0]])
    back = np.array([[1.0, 0.0, cx + tx], [0.0, 1.0, cy + ty], [0.0, 0.0, 1.0]])
    return back @ rot @ to_c


@dataclass(frozen=True)
class ShakyVideo:
    """A rendered-on-demand shaky video (see the module docstring).

    Attributes
    ----------
    height, width, num_frames : int
    cameras : ndarray of shape (T, 3, 3)
        ``C_t``: frame-t pixel coordinates to world coordinates.
    smooth_cameras : ndarray of shape (T, 3, 3)
        The jitter-free path ``T(pan * t)``.
    object_box : tuple of float or None
        (x, y, w, h) of the moving rectangle in world coordinates at frame 0.
    object_velocity : (float, float)
        World pixels per frame.
    """

    height: int
    width: int
    num_frames: int
    cameras: np.ndarray
    smooth_cameras: np.ndarray
    object_box: tuple[float, float, float, float] | None
    object_velocity: tuple[float, float]
    world: np.ndarray = field(repr=False)
    object_texture: np.ndarray | None = field(repr=False)
    offset: float = 0.0

    @property
    def motions(self) -> np.ndarray:
        """True inter-frame motions ``F_t = C_{t-1}^{-1} C_t`` (F_0 = I), (T, 3, 3)."""
        out = np.empty_like(self.cameras)
        out[0] = np.eye(3)
        out[1:] = np.linalg.solve(self.cameras[:-1], self.cameras[1:])
        return out

    def _world_coords(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        ys, xs = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        m = self.cameras[t]
        wx = m[0, 0] * xs + m[0, 1] * ys + m[0, 2]
        wy = m[1, 0] * xs + m[1, 1] * ys + m[1, 2]
        return wx, wy

    def _sample(self, image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        coords = np.stack([y, x])
        return np.stack(
            [
                ndimage.map_coordinates(image[..., c], coords, order=1, mode="reflect")
                for c in range(3)
            ],
            axis=-1,
        )

    def object_mask(self, t: int) -> np.ndarray:
        """Pixels of frame t covered by the moving object, (H, W) bool."""
        if self.object_box is None:
            return np.zeros((self.height, self.width), dtype=bool)
        wx, wy = self._world_coords(t)
        x0, y0, bw, bh = self.object_box
        ox, oy = x0 + self.object_velocity[0] * t, y0 + self.object_velocity[1] * t
        return (wx >= ox) & (wx < ox + bw) & (wy >= oy) & (wy < oy + bh)

    def background(self, t: int) -> np.ndarray:
        """Frame t without the object, (H, W, 3) float32 in [0, 1]."""
        wx, wy = self._world_coords(t)
        return self._sample(self.world, wx + self.offset, wy + self.offset).astype(np.float32)

    def frame(self, t: int) -> np.ndarray:
        """Frame t as (H, W, 3) uint8."""
        if not 0 <= t < self.num_frames:
            raise IndexError(f"frame index {t} outside [0, {self.num_frames})")
        img = self.background(t)
        if self.object_box is not None:
            mask = self.object_mask(t)
            if mask.any():
                wx, wy = self._world_coords(t)
                x0, y0 = self.object_box[:2]
                ox = x0 + self.object_velocity[0] * t
                oy = y0 + self.object_velocity[1] * t
                obj = self._sample(self.object_texture, wx - ox, wy - oy)
                img[mask] = obj[mask]
        return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)

    def __iter__(self) -> Iterator[np.ndarray]:
        for t in range(self.num_frames):
            yield self.frame(t)

    def __len__(self) -> int:
        return self.num_frames


def make_shaky_video(
    *,
    height: int = 120,
    width: int = 160,
    num_frames: int = 40,
    shift_jitter: float = 3.0,
    rotation_jitter: float = 0.5,
    pan: tuple[float, float] = (1.0, 0.3),
    moving_object: bool = True,
    object_velocity: tuple[float, float] = (-1.5, 0.5),
    rng: int | np.random.Generator | None = 0,
) -> ShakyVideo:
    """Make a shaky video with known camera path (see the module docstring).

    Parameters
    ----------
    height, width : int
        Frame size (at least 16).
    num_frames : int
        T (at least 1).
    shift_jitter : float, default 3
        Standard deviation of the per-frame shift jitter, pixels.
    rotation_jitter : float, default 0.5
        Standard deviation of the per-frame rotation jitter, degrees.
    pan : (float, float), default (1, 0.3)
        Smooth camera translation per frame, pixels.
    moving_object : bool, default True
        Add a rectangle (about a fifth of the frame side) moving over the world.
    object_velocity : (float, float), default (-1.5, 0.5)
        Its velocity in world pixels per frame.
    rng : int, Generator or None
        Seed for the textures and the jitter.

    Returns
    -------
    ShakyVideo

    Examples
    --------
    >>> video = make_shaky_video(height=32, width=40, num_frames=3)
    >>> video.frame(0).shape, video.motions.shape
    ((32, 40, 3), (3, 3, 3))
    """
    if height < 16 or width < 16:
        raise ValueError(f"height and width must be >= 16; got {height}x{width}")
    if num_frames < 1:
        raise ValueError(f"num_frames must be >= 1; got {num_frames}")
    if shift_jitter < 0 or rotation_jitter < 0:
        raise ValueError("shift_jitter and rotation_jitter must be >= 0")
    gen = np.random.default_rng(rng)
    t = np.arange(num_frames, dtype=np.float64)
    cx, cy = width / 2.0, height / 2.0
    smooth = np.stack([_similarity(0.0, pan[0] * k, pan[1] * k, cx, cy) for k in t])
    angles = gen.normal(0.0, rotation_jitter, num_frames)
    shifts = gen.normal(0.0, shift_jitter, (num_frames, 2))
    jitter = np.stack(
        [_similarity(a, s[0], s[1], cx, cy) for a, s in zip(angles, shifts, strict=True)]
    )
    cameras = smooth @ jitter
    span_x = abs(pan[0]) * num_frames + width
    span_y = abs(pan[1]) * num_frames + height
    margin = 4 * shift_jitter + 0.1 * max(height, width) + 8
    size_h = int(span_y + 2 * margin + height)
    size_w = int(span_x + 2 * margin + width)
    offset = float(margin + max(height, width) / 2)
    world = make_texture(size_h + int(offset), size_w + int(offset), rng=gen)
    box = None
    obj_tex = None
    if moving_object:
        bw, bh = 0.22 * width, 0.22 * height
        box = (cx - bw / 2 + 0.15 * width, cy - bh / 2, bw, bh)
        obj_tex = make_texture(int(bh) + 4, int(bw) + 4, rng=gen, scales=(1.0, 3.0))
    return ShakyVideo(
        height=height,
        width=width,
        num_frames=num_frames,
        cameras=cameras,
        smooth_cameras=smooth,
        object_box=box,
        object_velocity=tuple(float(v) for v in object_velocity),
        world=world,
        object_texture=obj_tex,
        offset=offset,
    )
