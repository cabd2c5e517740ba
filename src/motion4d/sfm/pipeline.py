"""From a video or a folder of photos to cameras and points: `run_sfm`.

Photos (a folder) go to COLMAP as they are, matched exhaustively. A video (a
video file or a glob of frames) is first reduced to keyframes
(`motion4d.sfm.frames.select_frames`), matched sequentially (each keyframe with
its next `overlap` keyframes, loop closure off), and with ``mask_moving`` the
moving objects are masked out of feature extraction so that the poses come from
the static background: by default the epipolar outliers of the keyframes
(`motion4d.sfm.moving`), which, unlike 2D layer motion, hold under a moving camera. The
``factorization`` engine instead factors the KLT tracks visible in every keyframe
(`motion4d.geometry.factorization`): orthographic (Tomasi-Kanade, metric) or
affine cameras.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from motion4d._registry import Registry
from motion4d._validate import check_choice, check_int
from motion4d.sfm._common import CAMERA_MODELS, SfMResult, list_images
from motion4d.sfm.colmap import reconstruct_colmap
from motion4d.sfm.frames import FrameSelection, select_frames
from motion4d.types import Tracks

__all__ = [
    "CAMERAS",
    "ENGINES",
    "MASK_METHODS",
    "SfMRun",
    "moving_object_masks",
    "parse_intrinsics",
    "run_sfm",
]

ENGINES = ("colmap", "factorization")
CAMERAS = ("perspective", "orthographic", "affine")


@dataclass(frozen=True)
class SfMRun:
    """What `run_sfm` produced.

    Attributes
    ----------
    result : SfMResult
    image_dir : Path
        Folder of the images the engine used (keyframes of a video are written there).
    image_names : tuple of str
        Those images, in order.
    times : dict of str to float
        Normalised time in [0, 1] of every keyframe of a video (empty for photos).
    selection : FrameSelection or None
        The keyframe selection of a video.
    masks : ndarray of shape (K, H, W), bool, or None
        The moving-object masks used (True = moving, excluded).
    """

    result: SfMResult
    image_dir: Path
    image_names: tuple[str, ...]
    times: dict[str, float]
    selection: FrameSelection | None = None
    masks: np.ndarray | None = None


def parse_intrinsics(text: str | os.PathLike[str]) -> tuple[float, float, float, float]:
    """Read ``fx,fy,cx,cy`` from a string or from a file holding them (or a 3x3 K).

    Raises
    ------
    ValueError
        If there are not 4 (or 9, a K matrix) finite numbers with fx, fy > 0.
    """
    raw = str(text)
    p = Path(raw)
    source = p.read_text(encoding="utf-8") if p.is_file() else raw
    try:
        values = np.array(source.replace(",", " ").split(), dtype=np.float64)
    except ValueError:
        raise ValueError(
            f"intrinsics must be 'fx,fy,cx,cy' or a file with them (or a 3x3 K); got {raw!r}"
        ) from None
    if values.size == 9:
        k = values.reshape(3, 3)
        values = np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]])
    if values.size != 4 or not np.isfinite(values).all() or values[0] <= 0 or values[1] <= 0:
        raise ValueError(
            f"intrinsics must be 4 finite numbers fx,fy,cx,cy with fx, fy > 0; got {raw!r}"
        )
    return tuple(float(v) for v in values)  # type: ignore[return-value]


def _epipolar_masks(frames, selection, *, rng, progress):
    from motion4d.sfm.moving import epipolar_masks

    return epipolar_masks(
        frames, selection.tracks, selection.indices, dilation=0, rng=rng, progress=progress
    ).masks


def _segment_masks(frames, selection, *, rng, progress):
    from motion4d.segment.video import segment_video

    # segmented on the keyframes only: a few pixels of motion between them
    return segment_video(frames[selection.indices], rng=rng).labels > 0


MASK_METHODS: Registry[Callable[..., np.ndarray]] = Registry("moving-mask method")
"""How ``--mask-moving`` finds moving objects; the first is the default."""
MASK_METHODS.register(
    "epipolar",
    _epipolar_masks,
    summary="epipolar outliers of robust F between keyframes, tracks + flow + graph cut "
    "(Torr & Murray 1993): works under a moving camera",
)
MASK_METHODS.register(
    "segment",
    _segment_masks,
    summary="motion4d.segment's default dense video segmentation (2D layers: a static scene "
    "seen with parallax splits into layers, so it suits a still camera)",
)


def moving_object_masks(
    frames: np.ndarray,
    selection: FrameSelection,
    *,
    method: str | None = None,
    dilation: int = 4,
    rng: int = 0,
    progress: Callable[[Iterable], Iterable] | None = None,
) -> np.ndarray:
    """Pixels of moving objects in each keyframe.

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3)
        The whole video.
    selection : FrameSelection
        Its keyframes and KLT tracks (`select_frames`).
    method : str, optional
        A `MASK_METHODS` name (default "epipolar", `motion4d.sfm.moving`).
    dilation : int, default 4
        Grow the masks by this many pixels (features on object boundaries mix motions).
    rng : int, default 0
    progress : callable, optional
        Wraps the method's inner loop (a progress bar).

    Returns
    -------
    ndarray of shape (K, H, W), bool
        True on moving objects in the K keyframes.
    """
    check_int(dilation, "dilation", minimum=0)
    fn = MASK_METHODS.get(method).function
    moving = np.asarray(fn(frames, selection, rng=rng, progress=progress), dtype=bool)
    if dilation > 0:
        st = ndimage.generate_binary_structure(2, 1)
        moving = np.stack([ndimage.binary_dilation(m, st, iterations=dilation) for m in moving])
    return moving


def _unmasked(tracks: Tracks, keys: np.ndarray, masks: np.ndarray | None) -> Tracks:
    """The tracks that fall on no moving-object mask in any keyframe.

    A track is one scene point: on a moving object in one keyframe, it is not a
    static point in the others either (where a mask may have missed it, or where
    it drifted across an occlusion boundary), so the whole track is dropped.
    """
    if masks is None:
        return tracks
    pts = np.array(tracks.points, dtype=np.float32)
    h, w = masks.shape[1:]
    moving = np.zeros(pts.shape[1], dtype=bool)
    for k, row in enumerate(keys):
        xy = np.round(np.nan_to_num(pts[row], nan=-1.0)).astype(int)
        inside = (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
        moving[inside] |= masks[k][xy[inside, 1], xy[inside, 0]]
    pts[:, moving] = np.nan
    return Tracks(pts, np.isfinite(pts[..., 0]))


def _run_tracks_file(src: Path, engine: str, camera: str, stages) -> SfMRun:
    """Factor the complete tracks of a tracks ``.npz`` / Hopkins ``.mat`` file."""
    from motion4d.io.hopkins import read_trajectories
    from motion4d.sfm.factor import reconstruct_factorization

    if engine != "factorization":
        raise ValueError("a TRACKS.npz / Hopkins .mat input needs --engine factorization")
    tracks, _ = read_trajectories(src, coordinates="pixels")
    if not np.isfinite(tracks.points[tracks.visible]).all():
        raise ValueError(f"{str(src)!r}: visible track points must be finite")
    rows = list(range(tracks.num_frames))
    names = [f"frame_{i:05d}" for i in rows]
    res = reconstruct_factorization(tracks, rows, names, affine=camera == "affine")
    for _ in stages:
        pass
    return SfMRun(res, src.parent, tuple(names), {})


def _is_video(source: Path) -> bool:
    from motion4d.io.video import IMAGE_EXTENSIONS

    if source.is_dir():
        return False
    return not (source.is_file() and source.suffix.lower() in IMAGE_EXTENSIONS)


def _read_video(source: str | os.PathLike[str]) -> np.ndarray:
    from motion4d.io.video import VideoReader

    frames = list(VideoReader(source))
    if not frames:
        raise ValueError(f"no frames in {str(source)!r}")
    return np.stack(frames)


def run_sfm(
    source: str | os.PathLike[str],
    workdir: str | os.PathLike[str],
    *,
    engine: str = "colmap",
    camera: str = "perspective",
    intrinsics: Sequence[float] | None = None,
    camera_model: str = "SIMPLE_RADIAL",
    mask_moving: bool = False,
    mask_method: str | None = None,
    masks: np.ndarray | None = None,
    use_tracks: bool = False,
    matcher: str | None = None,
    mapper: str = "auto",
    overlap: int = 10,
    loop_closure: bool = False,
    max_frames: int | None = 150,
    min_parallax: float | None = None,
    seed: int = 0,
    progress: Callable[[Iterable], Iterable] | None = None,
) -> SfMRun:
    """Reconstruct the cameras of a video or a photo folder.

    Parameters
    ----------
    source : path-like
        A folder of photos, a video (video file or glob of frames), or (factorization
        engine) a tracks ``.npz`` / Hopkins ``.mat`` file.
    workdir : path-like
        Scratch folder (keyframes, masks, COLMAP database).
    engine : {"colmap", "factorization"}, default "colmap"
    camera : {"perspective", "orthographic", "affine"}, default "perspective"
        COLMAP needs "perspective"; the factorization engine "orthographic" (metric
        Tomasi-Kanade) or "affine".
    intrinsics : (fx, fy, cx, cy), optional
        Known intrinsics (held fixed); else self-calibrated.
    camera_model : str, default "SIMPLE_RADIAL"
        COLMAP model when self-calibrating (`CAMERA_MODELS`).
    mask_moving : bool, default False
        Mask moving objects out of feature extraction (videos only): the keyframes
        are segmented by `moving_object_masks`.
    mask_method : str, optional
        A `MASK_METHODS` name for ``mask_moving`` (default "epipolar").
    masks : ndarray of shape (T, H, W), bool, optional
        Given moving-object masks of every video frame (instead of segmenting).
    use_tracks : bool, default False
        Add the keyframe selection's KLT tracks as correspondences (videos only;
        tracks on the masks are dropped).
    matcher : {"exhaustive", "sequential"}, optional
        Default: sequential for a video, exhaustive for photos.
    mapper : {"auto", "incremental", "global"}, default "auto"
    overlap : int, default 10
    loop_closure : bool, default False
    max_frames : int or None, default 150
        Most keyframes taken from a video.
    min_parallax : float, optional
        Keyframe parallax in pixels (`select_frames`).
    seed : int, default 0
    progress : callable, optional
        Wraps an iterable of the pipeline's stages (a progress bar).

    Returns
    -------
    SfMRun

    Raises
    ------
    ValueError
        Unknown engine / camera / camera model, fewer than 2 images, images of
        different sizes, a video too short to select frames from, masks for photos.
    """
    check_choice(engine, ENGINES, "engine")
    check_choice(camera, CAMERAS, "camera")
    if engine == "colmap" and camera != "perspective":
        raise ValueError(f"--camera {camera} needs --engine factorization (COLMAP is perspective)")
    if engine == "factorization" and camera == "perspective":
        raise ValueError("--engine factorization takes --camera orthographic or affine")
    if intrinsics is None:
        check_choice(camera_model, CAMERA_MODELS, "camera model")
    if mask_moving:
        MASK_METHODS.get(mask_method)
    src = Path(source)
    work = Path(workdir)
    work.mkdir(parents=True, exist_ok=True)
    stages = ["frames", "masks", "reconstruct"]
    it = iter(progress(stages) if progress is not None else stages)
    next(it, None)
    if src.suffix.lower() in (".npz", ".mat") and src.is_file():
        return _run_tracks_file(src, engine, camera, it)
    colmap = {
        "mapper": mapper,
        "overlap": overlap,
        "loop_closure": loop_closure,
        "camera_model": camera_model,
        "intrinsics": intrinsics,
        "seed": seed,
    }
    video = _is_video(src)
    if not video:
        if mask_moving or masks is not None:
            raise ValueError("--mask-moving needs a video (moving objects are found from motion)")
        if engine == "factorization" or use_tracks:
            raise ValueError("--engine factorization and --klt-tracks need a video")
        names = list_images(src)
        next(it, None)
        next(it, None)
        res = reconstruct_colmap(
            src, work / "colmap", image_names=names, matcher=matcher or "exhaustive", **colmap
        )
        for _ in it:
            pass
        return SfMRun(res, src, tuple(names), {})
    frames = _read_video(src)
    sel = select_frames(frames, max_frames=max_frames, min_parallax=min_parallax)
    keys = sel.indices
    t_last = max(len(frames) - 1, 1)
    image_dir = work / "images"
    image_dir.mkdir(exist_ok=True)
    from motion4d.io.image import write_image

    names = []
    for i in keys:
        name = f"frame_{int(i):05d}.png"
        write_image(image_dir / name, frames[i])
        names.append(name)
    times = {n: float(i) / t_last for n, i in zip(names, keys, strict=True)}
    next(it, None)
    used = None
    mask_dir = None
    if mask_moving or masks is not None:
        if masks is None:
            used = moving_object_masks(frames, sel, method=mask_method, rng=seed)
        else:
            masks = np.asarray(masks, dtype=bool)
            if masks.shape != frames.shape[:3]:
                raise ValueError(f"masks must have shape {frames.shape[:3]}; got {masks.shape}")
            used = masks[keys]
        mask_dir = work / "masks"
        mask_dir.mkdir(exist_ok=True)
        for name, m in zip(names, used, strict=True):
            write_image(mask_dir / f"{name}.png", np.where(m, 0, 255).astype(np.uint8))
    next(it, None)
    if engine == "factorization":
        from motion4d.sfm.factor import reconstruct_factorization

        res = reconstruct_factorization(
            sel.tracks, keys, names, affine=camera == "affine", masks=used
        )
    else:
        res = reconstruct_colmap(
            image_dir,
            work / "colmap",
            image_names=names,
            matcher=matcher or "sequential",
            mask_dir=mask_dir,
            tracks=_unmasked(sel.tracks, keys, used) if use_tracks else None,
            track_rows=list(keys) if use_tracks else None,
            video=True,
            **colmap,
        )
    for _ in it:
        pass
    return SfMRun(res, image_dir, tuple(names), times, sel, used)
