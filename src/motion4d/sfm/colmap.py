"""COLMAP as the SfM engine, through pycolmap: extraction, matching, mapping.

`reconstruct_colmap` runs SIFT extraction (with optional masks), exhaustive or
sequential matching (loop closure off by default) and incremental [1]_ or global
(GLOMAP [2]_) mapping, with known intrinsics held fixed or a camera model
self-calibrated in bundle adjustment. With ``mapper="auto"`` the incremental
mapper runs first and, when it leaves images unregistered, the global mapper runs
on the same matches and the model with more registered images (then the lower
reprojection error) is kept: incremental mapping can stall on weakly textured
rings (13 of the 16 Middlebury temple views here) where the global rotation and
position averaging keeps every connected view. The global mapper starts from
the focal length prior of each camera (GLOMAP [2]_ warns that it "depends on
reasonably good focal length priors"); self-calibrating, the database holds only
COLMAP's guess from the image size, so the cameras that the incremental model
calibrated are written back as priors first. On a handheld walk here (143
keyframes, 72 registered incrementally at f = 684 px) the global mapper failed
without them (two seeds on one set of matches; another run of the same command
kept all 143 images at f = 1795 px with radial k = 1.9, a degenerate
calibration) and registered all 143 with them (the same two seeds), at
f = 683-690 px and within 2 deg of the incremental model's relative rotations.

Initial pair on video. COLMAP's incremental mapper starts from a pair with at
least 100 verified inliers and a 16 deg median triangulation angle, defaults made
for photo collections with thousands of features per image. A video's keyframes
are close together by design, and a blurred phone frame gives a few hundred SIFT
features (30-90 inliers per keyframe pair on a handheld walk here), so no pair
qualified and, with ``min_model_size`` 3, COLMAP kept a handful of 3-image models
instead of trying again. Two of COLMAP's own rules handle this: for ``video=True``
its video preset (``OptionManager::ModifyForVideoData``: half the initial
triangulation angle, 8 deg; global bundle adjustment 1.4x less often), and its
relaxation of the initialisation (``IncrementalPipeline::Run``: halve the
inliers, then the angle, twice), which COLMAP applies only when no model came
out at all and which here runs while the largest model holds fewer than half of
the images, keeping the largest model of all attempts.

References
----------
.. [1] J. L. Schoenberger, J.-M. Frahm, "Structure-from-Motion Revisited", CVPR 2016.
.. [2] L. Pan, D. Barath, M. Pollefeys, J. L. Schoenberger, "Global Structure-from-
   Motion Revisited", ECCV 2024.
.. [3] J. Dong, S. Soatto, "Domain-Size Pooling in Local Descriptors: DSP-SIFT",
   CVPR 2015.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from motion4d._validate import check_choice
from motion4d.geometry.rotations import quat_to_matrix
from motion4d.sfm._common import (
    CAMERA_MODELS,
    SfMResult,
    check_image_sizes,
    list_images,
    require_pycolmap,
)
from motion4d.types import Camera, Tracks

pycolmap = require_pycolmap()

__all__ = ["MAPPERS", "MATCHERS", "reconstruct_colmap", "result_from_reconstruction"]

MATCHERS = ("exhaustive", "sequential")
MAPPERS = ("auto", "incremental", "global")
CAMERA_MODES = ("single", "auto", "per_image")


def _pinhole(camera: object) -> np.ndarray:
    cam = camera
    return np.asarray(cam.calibration_matrix(), dtype=np.float64)  # type: ignore[attr-defined]


def _rmse(rec: object) -> float:
    """RMS reprojection error over every observation of a pycolmap Reconstruction."""
    sq, n = 0.0, 0
    points = rec.points3D  # type: ignore[attr-defined]
    for image_id in rec.reg_image_ids():  # type: ignore[attr-defined]
        im = rec.images[image_id]  # type: ignore[attr-defined]
        obs = [(p.xy, points[p.point3D_id].xyz) for p in im.points2D if p.has_point3D()]
        if not obs:
            continue
        xy = np.array([o[0] for o in obs])
        xyz = np.array([o[1] for o in obs])
        m = im.cam_from_world().matrix()
        cam_pts = xyz @ m[:, :3].T + m[:, 3]
        proj = np.asarray(im.camera.img_from_cam(cam_pts))
        ok = np.isfinite(proj).all(axis=1)
        sq += float(np.sum((proj[ok] - xy[ok]) ** 2))
        n += int(ok.sum())
    return float(np.sqrt(sq / n)) if n else float("nan")


def result_from_reconstruction(
    rec: object, image_names: Sequence[str], engine: str, **stats: float
) -> SfMResult:
    """Convert a ``pycolmap.Reconstruction`` into an `SfMResult`."""
    cams: dict[str, Camera] = {}
    for image_id in rec.reg_image_ids():  # type: ignore[attr-defined]
        im = rec.images[image_id]  # type: ignore[attr-defined]
        pose = im.cam_from_world()
        x, y, z, w = np.asarray(pose.rotation.quat, dtype=np.float64)
        cam = im.camera
        cams[Path(im.name).name] = Camera(
            _pinhole(cam),
            quat_to_matrix(np.array([w, x, y, z])),
            np.asarray(pose.translation, dtype=np.float64),
            int(cam.width),
            int(cam.height),
        )
    pts = list(rec.points3D.values())  # type: ignore[attr-defined]
    xyz = np.array([p.xyz for p in pts], dtype=np.float64).reshape(-1, 3)
    rgb = np.array([p.color for p in pts], dtype=np.uint8).reshape(-1, 3)
    return SfMResult(
        cameras=cams,
        points=xyz,
        colors=rgb,
        image_names=tuple(image_names),
        reprojection_rmse=_rmse(rec),
        engine=engine,
        model=rec,
        stats=dict(stats),
    )


def _add_track_matches(db_path: Path, tracks: Tracks, rows: dict[str, int], overlap: int) -> None:
    """Append track points as keypoints and tracks as matches to a COLMAP database."""
    pts = np.asarray(tracks.points, dtype=np.float64)
    db = pycolmap.Database.open(db_path)
    try:
        images = sorted(db.read_all_images(), key=lambda im: rows[im.name])
        local: dict[int, tuple[np.ndarray, int]] = {}
        for im in images:
            row = rows[im.name]
            kp = np.asarray(db.read_keypoints(im.image_id), dtype=np.float32).reshape(-1, 6)
            vis = np.flatnonzero(np.isfinite(pts[row, :, 0]))
            new = np.zeros((vis.size, 6), np.float32)
            new[:, :2] = pts[row, vis] + 0.5  # COLMAP puts pixel centres at +0.5
            new[:, 2] = new[:, 5] = 1.0
            index = np.full(pts.shape[1], -1, np.int64)
            index[vis] = kp.shape[0] + np.arange(vis.size)
            local[im.image_id] = (index, kp.shape[0])
            db.update_keypoints(im.image_id, np.vstack([kp, new]))
        for a, im0 in enumerate(images):
            for im1 in images[a + 1 : a + 1 + overlap]:
                i0, i1 = local[im0.image_id][0], local[im1.image_id][0]
                both = (i0 >= 0) & (i1 >= 0)
                if not both.any():
                    continue
                klt = np.column_stack([i0[both], i1[both]]).astype(np.uint32)
                id0, id1 = im0.image_id, im1.image_id
                if pycolmap.should_swap_image_pair(id0, id1):
                    id0, id1, klt = id1, id0, klt[:, ::-1]
                # a pair SIFT matched already (asked of the database itself: the pair ids
                # of read_all_matches did not always find it, and a second write of a pair
                # violates the table's key)
                if db.exists_matches(id0, id1):
                    old = np.asarray(db.read_matches(id0, id1), np.uint32).reshape(-1, 2)
                    db.delete_matches(id0, id1)
                    klt = np.vstack([old, klt])
                db.write_matches(id0, id1, np.ascontiguousarray(klt))
    finally:
        db.close()


def _best(recs: dict) -> object | None:
    if not recs:
        return None
    return max(recs.values(), key=lambda r: (r.num_reg_images(), r.num_points3D()))


#: A model with fewer 3D points than COLMAP's ``abs_pose_min_num_inliers`` (its default)
#: could not register a single image from them: its poses are not constrained (seen on a
#: 36-frame handheld clip, where one initial pair left 5 registered images and 1 point).
MIN_MODEL_POINTS = 30


def _degenerate(num_points: int) -> bool:
    """Whether a model's points are too few to hold its poses (`MIN_MODEL_POINTS`)."""
    return num_points < MIN_MODEL_POINTS


def _choose(results: dict[str, SfMResult]) -> SfMResult:
    """The result to return: not degenerate first, then most registered, then lowest RMSE.

    A degenerate choice (every result is) carries a message, so it is not a success.
    """
    res = max(
        results.values(),
        key=lambda r: (not _degenerate(len(r.points)), r.num_registered, -r.reprojection_rmse),
    )
    if res.num_registered >= 2 and _degenerate(len(res.points)):
        res = replace(
            res,
            message=f"degenerate reconstruction: {len(res.points)} 3D points for "
            f"{res.num_registered} images (fewer than {MIN_MODEL_POINTS}, too few to "
            "hold the poses)",
        )
    return res


def _calibration_priors(db_path: Path, rec: object) -> None:
    """Write the cameras that `rec` calibrated into the database as focal priors.

    The global mapper reads each camera's ``has_prior_focal_length`` and starts from
    its parameters (module notes); cameras of `rec` replace those of the database
    with the same id.
    """
    db = pycolmap.Database.open(db_path)
    try:
        for cam_id, cam in rec.cameras.items():  # type: ignore[attr-defined]
            old = db.read_camera(cam_id)
            old.params = cam.params
            old.has_prior_focal_length = True
            db.update_camera(old)
    finally:
        db.close()


#: Initialisation relaxations of COLMAP's incremental pipeline (kNumInitRelaxations).
INIT_RELAXATIONS = 2


def _incremental(db: Path, root: Path, out: Path, opts: object, num_images: int) -> object | None:
    """Incremental mapping, relaxing the initial pair as COLMAP does (module notes).

    Each relaxation halves ``init_min_num_inliers`` and then ``init_min_tri_angle``
    (two mapper runs), as COLMAP's ``IncrementalPipeline::Run``; it stops as soon as
    one model holds at least half of the images.
    """
    best = None
    mapper = opts.mapper  # type: ignore[attr-defined]
    for attempt in range(2 * INIT_RELAXATIONS + 1):
        if attempt % 2 == 1:
            mapper.init_min_num_inliers = max(mapper.init_min_num_inliers // 2, 1)
        elif attempt > 0:
            mapper.init_min_tri_angle /= 2
        run_dir = out / str(attempt)
        run_dir.mkdir(parents=True, exist_ok=True)
        rec = _best(pycolmap.incremental_mapping(db, root, run_dir, options=opts))
        if rec is not None and (best is None or _best({0: rec, 1: best}) is rec):
            best = rec
        if best is not None and 2 * best.num_reg_images() >= num_images:  # type: ignore[attr-defined]
            break
    return best


def reconstruct_colmap(
    image_dir: str | os.PathLike[str],
    workdir: str | os.PathLike[str],
    *,
    image_names: Sequence[str] | None = None,
    matcher: str = "exhaustive",
    mapper: str = "auto",
    overlap: int = 10,
    loop_closure: bool = False,
    camera_model: str = "SIMPLE_RADIAL",
    intrinsics: Sequence[float] | None = None,
    mask_dir: str | os.PathLike[str] | None = None,
    max_image_size: int = -1,
    min_model_size: int = 3,
    dsp_sift: bool = False,
    guided_matching: bool = False,
    refine_principal_point: bool | None = None,
    camera_mode: str = "single",
    tracks: Tracks | None = None,
    track_rows: Sequence[int] | None = None,
    video: bool = False,
    seed: int = 0,
    num_threads: int = -1,
) -> SfMResult:
    """Reconstruct cameras and sparse points from the images of a folder with COLMAP.

    Parameters
    ----------
    image_dir : path-like
        Folder holding the images (all of one camera: one shared intrinsics).
    workdir : path-like
        Scratch folder for COLMAP's database and models (created).
    image_names : sequence of str, optional
        Which files of `image_dir` to use, in order (a video's frames in time order
        for sequential matching); all images by default.
    matcher : {"exhaustive", "sequential"}, default "exhaustive"
        Every pair, or each image with its `overlap` successors (video).
    mapper : {"auto", "incremental", "global"}, default "auto"
        See the module notes.
    overlap : int, default 10
        Successors matched to each image with ``matcher="sequential"``.
    loop_closure : bool, default False
        Vocabulary-tree loop detection in sequential matching (needs a vocabulary
        tree, which pycolmap downloads: off by default).
    camera_model : str, default "SIMPLE_RADIAL"
        One of `motion4d.sfm._common.CAMERA_MODELS` when self-calibrating.
    intrinsics : (fx, fy, cx, cy), optional
        Known pinhole intrinsics: the camera is ``PINHOLE`` and held fixed in bundle
        adjustment. Without them the focal length (and distortion of the model) are
        self-calibrated from a prior of 1.2 x the larger image side.
    mask_dir : path-like, optional
        Folder of ``<image name>.png`` masks: features where the mask is 0 are not
        extracted (moving objects).
    max_image_size : int, default -1
        Downscale larger images for extraction (-1: full size).
    min_model_size : int, default 3
        Smallest model kept (COLMAP's default is 10, too many for short clips).
    dsp_sift : bool, default False
        Domain-size pooled SIFT descriptors with affine-adapted keypoints [3]_.
    guided_matching : bool, default False
        Re-match each verified pair guided by its two-view geometry.
    refine_principal_point : bool, optional
        Refine the principal point in bundle adjustment when self-calibrating. By
        default on when one camera is shared by every image (``camera_mode``
        "single"), which constrains it by all of them; off otherwise (one image
        alone does not determine it). COLMAP starts it at the image centre: the
        Strecha and Middlebury principal points are 5 and 18 px away from it.
    camera_mode : {"single", "auto", "per_image"}, default "single"
        One camera shared by every image, COLMAP's grouping by size and EXIF, or a
        camera (focal length) per image.
    tracks : Tracks, optional
        motion4d KLT tracks of a video, added as correspondences: each track point
        becomes a keypoint of its image and each track a match between the images
        (matched pairs only: consecutive `overlap` images for sequential matching)
        where it is visible; SIFT and track matches are then verified together.
    track_rows : sequence of int, optional
        Row of `tracks` of each image of `image_names` (required with `tracks`).
    video : bool, default False
        The images are keyframes of one video: COLMAP's video preset for the
        incremental mapper (module notes).
    seed : int, default 0
        Random seed of COLMAP's RANSAC and mapper.
    num_threads : int, default -1
        -1 uses every core.

    Returns
    -------
    SfMResult
        Falsy with a message when fewer than two images registered.

    Raises
    ------
    ValueError
        Unknown matcher, mapper or camera model, fewer than 2 images, images of
        different sizes, or invalid intrinsics.
    """
    check_choice(matcher, MATCHERS, "matcher")
    check_choice(mapper, MAPPERS, "mapper")
    if intrinsics is None:
        check_choice(camera_model, CAMERA_MODELS, "camera_model")
    else:
        k = np.asarray(intrinsics, dtype=np.float64)
        if k.shape != (4,) or not np.isfinite(k).all() or k[0] <= 0 or k[1] <= 0:
            raise ValueError(
                f"intrinsics must be 4 finite numbers fx, fy > 0, cx, cy; got {intrinsics!r}"
            )
    root = Path(image_dir)
    names = list(image_names) if image_names is not None else list_images(root)
    if len(names) < 2:
        raise ValueError(f"structure from motion needs at least 2 images; got {len(names)}")
    check_image_sizes(root, names)
    work = Path(workdir)
    work.mkdir(parents=True, exist_ok=True)
    db = work / "database.db"
    if db.exists():
        db.unlink()
    start = time.perf_counter()
    pycolmap.set_random_seed(int(seed))
    reader = pycolmap.ImageReaderOptions()
    if intrinsics is not None:
        reader.camera_model = "PINHOLE"
        reader.camera_params = ",".join(f"{v:.10g}" for v in intrinsics)
    else:
        reader.camera_model = camera_model
    if mask_dir is not None:
        reader.mask_path = Path(mask_dir)
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.max_image_size = int(max_image_size)
    extraction.num_threads = num_threads
    if dsp_sift:
        extraction.sift.domain_size_pooling = True
        extraction.sift.estimate_affine_shape = True
    pycolmap.extract_features(
        db,
        root,
        image_names=names,
        camera_mode=getattr(
            pycolmap.CameraMode, check_choice(camera_mode, CAMERA_MODES, "camera_mode").upper()
        ),
        reader_options=reader,
        extraction_options=extraction,
        device=pycolmap.Device.cpu,
    )
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = num_threads
    matching.guided_matching = bool(guided_matching)
    if tracks is not None:
        if track_rows is None or len(track_rows) != len(names):
            raise ValueError("track_rows must give the tracks row of every image")
        matching.skip_geometric_verification = True
    if matcher == "sequential":
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = int(overlap)
        pairing.loop_detection = bool(loop_closure)
        pycolmap.match_sequential(
            db, matching_options=matching, pairing_options=pairing, device=pycolmap.Device.cpu
        )
    else:
        pycolmap.match_exhaustive(db, matching_options=matching, device=pycolmap.Device.cpu)
    if tracks is not None:
        _add_track_matches(
            db,
            tracks,
            dict(zip(names, track_rows, strict=True)),
            overlap if matcher == "sequential" else len(names),
        )
        pycolmap.geometric_verification(db)
    matched = time.perf_counter() - start
    fixed = intrinsics is not None
    if refine_principal_point is None:
        refine_principal_point = camera_mode == "single"
    recs: dict[str, object] = {}
    if mapper in ("auto", "incremental"):
        opts = pycolmap.IncrementalPipelineOptions()
        opts.min_model_size = int(min_model_size)
        opts.random_seed = int(seed)
        opts.num_threads = num_threads
        if fixed:
            opts.ba_refine_focal_length = False
            opts.ba_refine_principal_point = False
            opts.ba_refine_extra_params = False
            opts.mapper.abs_pose_refine_focal_length = False
            opts.mapper.abs_pose_refine_extra_params = False
        else:
            opts.ba_refine_principal_point = bool(refine_principal_point)
        if video:  # COLMAP's OptionManager::ModifyForVideoData
            opts.mapper.init_min_tri_angle /= 2
            opts.ba_global_frames_ratio = 1.4
            opts.ba_global_points_ratio = 1.4
        best = _incremental(db, root, work / "incremental", opts, len(names))
        if best is not None:
            recs["colmap-incremental"] = best
    inc = recs.get("colmap-incremental")
    weak = inc is None or _degenerate(inc.num_points3D())
    if mapper == "global" or (mapper == "auto" and (weak or inc.num_reg_images() < len(names))):
        if not weak and not fixed:
            _calibration_priors(db, inc)
        gopts = pycolmap.GlobalPipelineOptions()
        gopts.min_model_size = int(min_model_size)
        gopts.random_seed = int(seed)
        gopts.num_threads = num_threads
        if fixed:
            gopts.mapper.bundle_adjustment.refine_focal_length = False
            gopts.mapper.bundle_adjustment.refine_principal_point = False
            gopts.mapper.bundle_adjustment.refine_extra_params = False
        else:
            gopts.mapper.bundle_adjustment.refine_principal_point = bool(refine_principal_point)
        out = work / "global"
        out.mkdir(exist_ok=True)
        best = _best(pycolmap.global_mapping(db, root, out, options=gopts))
        if best is not None:
            recs["colmap-global"] = best
    seconds = time.perf_counter() - start
    if not recs:
        return SfMResult(
            {},
            np.zeros((0, 3)),
            np.zeros((0, 3), np.uint8),
            tuple(names),
            float("nan"),
            f"colmap-{mapper}",
            message=f"no image registered (of {len(names)}): COLMAP found no "
            "initial pair with enough matches",
            stats={"seconds": seconds},
        )
    results = {
        name: result_from_reconstruction(
            rec, names, name, seconds=seconds, matching_seconds=matched
        )
        for name, rec in recs.items()
    }
    res = _choose(results)
    if res.num_registered < 2:
        return SfMResult(
            res.cameras,
            res.points,
            res.colors,
            res.image_names,
            res.reprojection_rmse,
            res.engine,
            message=f"only {res.num_registered} of {len(names)} images registered",
            model=res.model,
            stats=res.stats,
        )
    return res
