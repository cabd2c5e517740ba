"""Descriptor matching for large motion and brightness change: SIFT, ORB and MSER.

Keypoints and descriptors come from OpenCV: SIFT (Lowe [1]_), ORB (Rublee et
al. [2]_) and MSER regions (Matas et al. [3]_, described by a SIFT descriptor
of the region's equivalent circle). Matching is ours: nearest neighbours in
descriptor space (L2 for SIFT, Hamming for ORB), Lowe's ratio test
(``d1 / d2 < ratio`` between the nearest and second-nearest neighbour [1]_),
a mutual (cross) check, and geometric verification with RANSAC from
`motion4d.geometry` (a homography, an affine map or a fundamental matrix; for
tracking, sequential RANSAC with one homography per moving layer).

`DescriptorTracker` chains frame-to-frame matches into tracks; `track_descriptors`
runs it over a sequence.

References
----------
.. [1] D. G. Lowe, "Distinctive Image Features from Scale-Invariant Keypoints",
   IJCV 60(2), 2004.
.. [2] E. Rublee, V. Rabaud, K. Konolige and G. Bradski, "ORB: an efficient
   alternative to SIFT or SURF", ICCV 2011.
.. [3] J. Matas, O. Chum, M. Urban and T. Pajdla, "Robust Wide Baseline Stereo
   from Maximally Stable Extremal Regions", BMVC 2002.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from motion4d._validate import check_choice, check_image, check_int, check_positive
from motion4d.track._common import StreamingTracker, feed_frames
from motion4d.types import Tracks

__all__ = [
    "DESCRIPTOR_METHODS",
    "VERIFY_MODELS",
    "DescriptorTracker",
    "Features",
    "MatchResult",
    "detect_features",
    "match_descriptors",
    "match_features",
    "track_descriptors",
]

DESCRIPTOR_METHODS = ("sift", "orb", "mser")
VERIFY_MODELS = ("homography", "affine", "fundamental", "none")

_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], np.uint8)


@dataclass(frozen=True)
class Features:
    """Keypoints of one image with their descriptors.

    Attributes
    ----------
    points : ndarray of shape (N, 2), float64
        (x, y) keypoint positions.
    descriptors : ndarray of shape (N, D)
        float32 (SIFT, MSER) or uint8 bit strings (ORB).
    sizes : ndarray of shape (N,), float64
        Keypoint diameters in pixels.
    metric : {"l2", "hamming"}
        Distance between descriptors.
    """

    points: np.ndarray
    descriptors: np.ndarray
    sizes: np.ndarray
    metric: str

    def __len__(self) -> int:
        return len(self.points)


@dataclass(frozen=True)
class MatchResult:
    """Verified correspondences between two images; falsy (with `message`) when too few.

    Attributes
    ----------
    points0, points1 : ndarray of shape (M, 2), float64
        Matched positions in the first and second image (all tentative matches).
    inliers : ndarray of shape (M,), bool
        Matches consistent with `model` (all True without verification).
    model : object or None
        The fitted geometric model (`motion4d.geometry`), None without one.
    indices : ndarray of shape (M, 2), int64
        Feature indices (into the two `Features`) of each match.
    message : str
        Empty on success, the reason otherwise.
    """

    points0: np.ndarray
    points1: np.ndarray
    inliers: np.ndarray
    model: object
    indices: np.ndarray
    message: str = ""

    def __bool__(self) -> bool:
        return not self.message

    @property
    def num_inliers(self) -> int:
        """Number of verified matches."""
        return int(np.count_nonzero(self.inliers))


def _to_u8(img: np.ndarray) -> np.ndarray:
    return (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def detect_features(
    image: np.ndarray, *, method: str = "sift", max_features: int = 2000
) -> Features:
    """Detect keypoints and compute their descriptors with OpenCV.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, 3)
        Image (uint8 or float in [0, 1]).
    method : {"sift", "orb", "mser"}, default "sift"
        Detector and descriptor; "mser" describes each maximally stable region by
        the SIFT descriptor of the circle of equal area at its centroid.
    max_features : int, default 2000
        Most keypoints kept (the strongest).

    Returns
    -------
    Features
    """
    import cv2

    img = check_image(image, "image", gray=True, min_size=8)
    check_choice(method, DESCRIPTOR_METHODS, "descriptor method")
    max_features = check_int(max_features, "max_features", minimum=1)
    u8 = _to_u8(img)
    if method == "sift":
        kps, desc = cv2.SIFT_create(nfeatures=int(max_features)).detectAndCompute(u8, None)
        metric = "l2"
    elif method == "orb":
        kps, desc = cv2.ORB_create(nfeatures=int(max_features)).detectAndCompute(u8, None)
        metric = "hamming"
    else:
        regions, _ = cv2.MSER_create().detectRegions(u8)
        kps = []
        for reg in regions:
            c = reg.mean(axis=0)
            diameter = 2.0 * np.sqrt(len(reg) / np.pi)
            kps.append(cv2.KeyPoint(float(c[0]), float(c[1]), float(max(diameter, 4.0))))
        kps = kps[: int(max_features)]
        if kps:
            kps, desc = cv2.SIFT_create().compute(u8, kps)
        else:
            desc = None
        metric = "l2"
    dim = 32 if metric == "hamming" else 128
    dtype = np.uint8 if metric == "hamming" else np.float32
    if desc is None or len(kps) == 0:
        return Features(np.zeros((0, 2)), np.zeros((0, dim), dtype), np.zeros(0), metric)
    pts = np.array([kp.pt for kp in kps], np.float64).reshape(-1, 2)
    sizes = np.array([kp.size for kp in kps], np.float64)
    return Features(pts, np.asarray(desc, dtype), sizes, metric)


def _distances(d0: np.ndarray, d1: np.ndarray, metric: str) -> np.ndarray:
    """(N0, N1) descriptor distances (float32)."""
    if metric == "l2":
        a = d0.astype(np.float32)
        b = d1.astype(np.float32)
        sq = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * (a @ b.T)
        return np.sqrt(np.maximum(sq, 0.0))
    out = np.empty((len(d0), len(d1)), np.float32)
    for lo in range(0, len(d0), 256):
        x = np.bitwise_xor(d0[lo : lo + 256, None, :], d1[None, :, :])
        out[lo : lo + 256] = _POPCOUNT[x].sum(axis=2, dtype=np.int32)
    return out


def match_descriptors(
    descriptors0: np.ndarray,
    descriptors1: np.ndarray,
    *,
    metric: str = "l2",
    ratio: float | None = 0.8,
    mutual: bool = True,
) -> np.ndarray:
    """Nearest-neighbour matches with Lowe's ratio test and a mutual check.

    Parameters
    ----------
    descriptors0 : ndarray of shape (N0, D)
    descriptors1 : ndarray of shape (N1, D)
        float descriptors (``metric="l2"``) or uint8 bit strings (``"hamming"``).
    metric : {"l2", "hamming"}, default "l2"
    ratio : float or None, default 0.8
        Keep a match when the nearest distance is below `ratio` times the second
        nearest [1]_; None disables the test.
    mutual : bool, default True
        Keep a match only when each descriptor is the other's nearest neighbour.

    Returns
    -------
    ndarray of shape (M, 2), int64
        Index pairs (i into `descriptors0`, j into `descriptors1`), sorted by i.
    """
    d0 = np.asarray(descriptors0)
    d1 = np.asarray(descriptors1)
    if metric not in ("l2", "hamming"):
        raise ValueError(f"metric must be 'l2' or 'hamming'; got {metric!r}")
    for name, d in (("descriptors0", d0), ("descriptors1", d1)):
        if d.ndim != 2:
            raise ValueError(f"{name} must have shape (N, D); got {d.shape}")
        if metric == "hamming" and d.dtype != np.uint8:
            raise TypeError(f"{name} must be uint8 for the Hamming metric; got {d.dtype}")
    if d0.shape[1] != d1.shape[1]:
        raise ValueError(
            f"descriptors1 must have the length of descriptors0 ({d0.shape[1]}); got {d1.shape[1]}"
        )
    if ratio is not None and not 0.0 < float(ratio) <= 1.0:
        raise ValueError(f"ratio must be in (0, 1] or None; got {ratio!r}")
    if len(d0) == 0 or len(d1) == 0:
        return np.zeros((0, 2), np.int64)
    dist = _distances(d0, d1, metric)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(d0))
    keep = np.ones(len(d0), bool)
    if ratio is not None:
        if dist.shape[1] < 2:
            keep[:] = False
        else:
            two = np.partition(dist, 1, axis=1)[:, :2]
            keep &= two[:, 0] < float(ratio) * two[:, 1]
    if mutual:
        back = np.argmin(dist, axis=0)
        keep &= back[best] == rows
    return np.stack([rows[keep], best[keep]], axis=1).astype(np.int64)


def _model_class(model: str):
    from motion4d import geometry

    return {
        "homography": geometry.HomographyModel,
        "affine": geometry.AffineModel,
        "fundamental": geometry.FundamentalModel,
    }[model]


def match_features(
    image0: np.ndarray,
    image1: np.ndarray,
    *,
    method: str = "sift",
    max_features: int = 2000,
    ratio: float | None = 0.8,
    mutual: bool = True,
    model: str = "homography",
    threshold: float = 3.0,
    rng: int | np.random.Generator | None = 0,
) -> MatchResult:
    """Detect, describe, match and geometrically verify features of two images.

    Parameters
    ----------
    image0, image1 : ndarray of shape (H, W) or (H, W, 3)
        The two images (they may differ in size).
    method : {"sift", "orb", "mser"}, default "sift"
    max_features : int, default 2000
    ratio : float or None, default 0.8
        Lowe's ratio test (see `match_descriptors`).
    mutual : bool, default True
    model : {"homography", "affine", "fundamental", "none"}, default "homography"
        Model fitted by LO-RANSAC (`motion4d.geometry.lo_ransac`) to verify the
        matches; "none" keeps all tentative matches.
    threshold : float, default 3
        RANSAC inlier threshold in pixels.
    rng : int or numpy.random.Generator, optional
        Seed of RANSAC.

    Returns
    -------
    MatchResult
        Falsy with a message when there are too few matches or RANSAC finds no model.
    """
    check_choice(model, VERIFY_MODELS, "verification model")
    check_positive(threshold, "threshold")
    f0 = detect_features(image0, method=method, max_features=max_features)
    f1 = detect_features(image1, method=method, max_features=max_features)
    idx = match_descriptors(
        f0.descriptors, f1.descriptors, metric=f0.metric, ratio=ratio, mutual=mutual
    )
    p0, p1 = f0.points[idx[:, 0]], f1.points[idx[:, 1]]
    if model == "none":
        return MatchResult(p0, p1, np.ones(len(idx), bool), None, idx)
    from motion4d.geometry import lo_ransac

    cls = _model_class(model)
    if len(idx) < cls.min_samples:
        return MatchResult(
            p0,
            p1,
            np.zeros(len(idx), bool),
            None,
            idx,
            f"only {len(idx)} tentative matches; a {model} needs {cls.min_samples}",
        )
    res = lo_ransac(p0, p1, cls, threshold=float(threshold), rng=rng)
    if not res:
        return MatchResult(p0, p1, np.zeros(len(idx), bool), None, idx, res.message)
    return MatchResult(p0, p1, res.inliers.copy(), res.model, idx)


class DescriptorTracker(StreamingTracker):
    """Streaming tracks from frame-to-frame descriptor matches.

    In each frame features are detected and matched with those of the previous
    frame (ratio test, mutual check); the matches are verified by sequential
    RANSAC with one homography per motion (`motion4d.geometry.sequential_ransac`),
    so independently moving layers survive while outliers do not. A feature
    matched to one of the previous frame continues its track; any other starts a
    new one.

    Parameters
    ----------
    method : {"sift", "orb", "mser"}, default "sift"
    max_features : int, default 2000
    ratio : float or None, default 0.8
    mutual : bool, default True
    verify : bool, default True
        Run the geometric verification.
    threshold : float, default 3
        RANSAC inlier threshold (pixels).
    max_models : int, default 5
        Most motions (homographies) the verification looks for.
    rng : int or numpy.random.Generator, optional
        Seed of RANSAC.
    """

    def __init__(
        self,
        *,
        method: str = "sift",
        max_features: int = 2000,
        ratio: float | None = 0.8,
        mutual: bool = True,
        verify: bool = True,
        threshold: float = 3.0,
        max_models: int = 5,
        rng: int | np.random.Generator | None = 0,
    ) -> None:
        check_choice(method, DESCRIPTOR_METHODS, "descriptor method")
        check_positive(threshold, "threshold")
        self.method = method
        self.max_features = int(max_features)
        self.ratio = ratio
        self.mutual = bool(mutual)
        self.verify = bool(verify)
        self.threshold = float(threshold)
        self.max_models = int(max_models)
        self._rng = np.random.default_rng(rng)
        super().__init__()
        self._prev: Features | None = None
        self._prev_ids = np.zeros(0, np.int64)

    def update(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Match the features of `frame` with the previous frame's.

        Returns
        -------
        ids : ndarray of shape (M,), int64
            Track index of every feature of `frame`.
        points : ndarray of shape (M, 2), float64
        """
        img = self._check_next(frame)
        feats = detect_features(img, method=self.method, max_features=self.max_features)
        ids = np.full(len(feats), -1, np.int64)
        if self._prev is not None and len(feats) and len(self._prev):
            idx = match_descriptors(
                self._prev.descriptors,
                feats.descriptors,
                metric=feats.metric,
                ratio=self.ratio,
                mutual=self.mutual,
            )
            if self.verify and len(idx):
                idx = idx[self._verified(self._prev.points[idx[:, 0]], feats.points[idx[:, 1]])]
            ids[idx[:, 1]] = self._prev_ids[idx[:, 0]]
        fresh = ids < 0
        ids[fresh] = self._new_ids(int(fresh.sum()))
        self._prev = feats
        self._prev_ids = ids
        self._record(ids, feats.points)
        return ids.copy(), feats.points.copy()

    @property
    def features(self) -> Features | None:
        """Features (keypoints and descriptors) of the last frame, None before the first."""
        return self._prev

    def _verified(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        from motion4d.geometry import HomographyModel, sequential_ransac

        if len(p0) < 2 * HomographyModel.min_samples:
            return np.zeros(len(p0), bool)
        res = sequential_ransac(
            p0,
            p1,
            HomographyModel,
            threshold=self.threshold,
            max_models=self.max_models,
            min_inliers=max(8, int(np.ceil(0.02 * len(p0)))),
            rng=self._rng,
        )
        return res.labels >= 0

    def tracks(self, *, min_length: int = 2) -> Tracks:
        """Trajectories so far, keeping those seen in at least `min_length` frames."""
        return super().tracks(min_length=min_length)


def track_descriptors(
    frames: Iterable[np.ndarray], *, min_length: int = 2, **options: object
) -> Tracks:
    """Track descriptor matches through a sequence (one-call form of `DescriptorTracker`).

    Parameters
    ----------
    frames : iterable of ndarray of shape (H, W) or (H, W, 3)
    min_length : int, default 2
        Drop tracks seen in fewer frames.
    **options
        Keyword options of `DescriptorTracker`.

    Returns
    -------
    Tracks

    Raises
    ------
    ValueError
        If there are fewer than two frames or the frames change size.
    """
    return feed_frames(DescriptorTracker(**options), frames).tracks(min_length=min_length)
