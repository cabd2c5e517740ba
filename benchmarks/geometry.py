"""Benchmark the 2D motion models and robust estimators against OpenCV.

Correspondences are generated (no data set is read; ``--data`` is accepted for a
uniform command line and ignored): N points uniform in a 640 x 480 image, mapped
by a random transform of each model (or seen by two cameras for the fundamental
matrix), Gaussian noise of standard deviation ``noise`` px added to every
coordinate of both images, and a fraction of the correspondences replaced by
uniform outliers. A "near-collinear" configuration puts the source points within
0.5 px of one line. Every method gets the same threshold, ``max(1, 3 sqrt(2)
noise)`` px (the transfer residual then has standard deviation about
``sqrt(2) noise``), confidence 0.99 and at most 2,000 iterations.

Metrics, averaged over ``--trials`` seeds (runs that return no model count in
"found" only):

- recall / precision of the returned inlier set against the true inliers;
- transfer error: RMS over the true inliers of ``|T_est(x) - T_true(x)|`` on the
  noise-free source points (for F: RMS Sampson distance of the noise-free
  correspondences under the estimate);
- runtime: median over the trials of the best of 3 identical runs (same seed),
  in milliseconds, wall clock and process CPU time (the latter is less sensitive
  to other jobs on a shared machine; OpenCV may use several threads).

Usage::

    python benchmarks/geometry.py [--trials 5] [--full] [--targets-only]
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections.abc import Callable

import cv2
import numpy as np

from motion4d.geometry import (
    AffineModel,
    EuclideanModel,
    FundamentalModel,
    HomographyModel,
    SimilarityModel,
    TranslationModel,
    intrinsics_matrix,
    project,
    ransac,
    so3_exp,
)
from motion4d.types import Camera

W, H = 640.0, 480.0
CONFIDENCE = 0.99
MAX_ITER = 2000


def random_transform(name: str, rng: np.random.Generator) -> np.ndarray:
    a = rng.uniform(-0.3, 0.3)
    s = rng.uniform(0.8, 1.25)
    m = np.eye(3)
    m[:2, 2] = rng.uniform(-30, 30, 2)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    if name == "euclidean":
        m[:2, :2] = rot
    elif name == "similarity":
        m[:2, :2] = s * rot
    elif name == "affine":
        m[:2, :2] = rot @ np.diag([s, rng.uniform(0.8, 1.25)]) + rng.uniform(-0.1, 0.1, (2, 2))
    elif name == "homography":
        m[:2, :2] = rot * s + rng.uniform(-0.1, 0.1, (2, 2))
        m[2, :2] = rng.uniform(-4e-4, 4e-4, 2)
        # keep the image centre fixed-ish so the points stay in view
        c = np.array([W / 2, H / 2, 1.0])
        p = m @ c
        m[:2, 2] += (c[:2] - p[:2] / p[2]) * p[2]
    return m


def apply(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    h = np.column_stack([p, np.ones(len(p))]) @ m.T
    return h[:, :2] / h[:, 2:]


def noisy(p, noise, rng):
    """`p` plus Gaussian noise of standard deviation `noise` (a copy when it is 0)."""
    return p + rng.normal(0, noise, p.shape) if noise > 0 else p.copy()


def add_outliers(d, outliers, rng):
    """Replace a fraction `outliers` of the rows of `d` by uniform pixels; the inlier mask."""
    n = len(d)
    k = round(outliers * n)
    truth = np.ones(n, dtype=bool)
    if k:
        out = rng.choice(n, k, replace=False)
        d[out] = rng.uniform([0, 0], [W, H], (k, 2))
        truth[out] = False
    return truth


def planar_problem(name, n, noise, outliers, rng, *, collinear=False):
    m = random_transform(name, rng)
    if collinear:
        t = rng.uniform(0, 1, n)
        src = np.column_stack([40 + 560 * t, 60 + 360 * t])
        normal = np.array([-360.0, 560.0]) / math.hypot(560, 360)
        src = src + rng.uniform(-0.5, 0.5, (n, 1)) * normal
    else:
        src = rng.uniform([0, 0], [W, H], (n, 2))
    clean = apply(m, src)
    s = noisy(src, noise, rng)
    d = noisy(clean, noise, rng)
    truth = add_outliers(d, outliers, rng)
    return {"m": m, "src_clean": src, "clean": clean, "src": s, "dst": d, "truth": truth}


def fundamental_problem(n, noise, outliers, rng):
    k_mat = intrinsics_matrix(600.0, 600.0, W / 2, H / 2)
    cam0 = Camera(k_mat, np.eye(3), np.zeros(3), int(W), int(H))
    cam1 = Camera(k_mat, so3_exp(rng.normal(0, 0.08, 3)), np.array([-0.7, 0.1, 0.1]), 640, 480)
    x = rng.uniform([-2.5, -2, 4], [2.5, 2, 10], (n, 3))
    p0, p1 = project(cam0, x)[0], project(cam1, x)[0]
    s = noisy(p0, noise, rng)
    d = noisy(p1, noise, rng)
    truth = add_outliers(d, outliers, rng)
    return {"src_clean": p0, "clean": p1, "src": s, "dst": d, "truth": truth}


# ------------------------------------------------------------------ methods


def ours(cls, lo: bool) -> Callable:
    def run(src, dst, thr, seed):
        res = ransac(
            src,
            dst,
            cls,
            threshold=thr,
            confidence=CONFIDENCE,
            max_iter=MAX_ITER,
            local_optimization=lo,
            rng=seed,
        )
        return (res.model.matrix, res.inliers) if res else (None, None)

    return run


def cv_affine(partial: bool) -> Callable:
    def run(src, dst, thr, seed):
        cv2.setRNGSeed(seed)
        fn = cv2.estimateAffinePartial2D if partial else cv2.estimateAffine2D
        m, mask = fn(
            src,
            dst,
            method=cv2.RANSAC,
            ransacReprojThreshold=thr,
            maxIters=MAX_ITER,
            confidence=CONFIDENCE,
        )
        if m is None:
            return None, None
        return np.vstack([m, [0, 0, 1]]), mask.ravel().astype(bool)

    return run


def cv_homography(method: int) -> Callable:
    def run(src, dst, thr, seed):
        cv2.setRNGSeed(seed)
        m, mask = cv2.findHomography(
            src, dst, method, thr, maxIters=MAX_ITER, confidence=CONFIDENCE
        )
        if m is None:
            return None, None
        return m, mask.ravel().astype(bool)

    return run


def cv_fundamental(method: int) -> Callable:
    def run(src, dst, thr, seed):
        cv2.setRNGSeed(seed)
        m, mask = cv2.findFundamentalMat(src, dst, method, thr, CONFIDENCE, MAX_ITER)
        if m is None or m.shape != (3, 3):
            return None, None
        return m, mask.ravel().astype(bool)

    return run


METHODS = {
    "translation": [
        ("ours RANSAC (MSAC)", ours(TranslationModel, False)),
        ("ours LO-RANSAC", ours(TranslationModel, True)),
    ],
    "euclidean": [
        ("ours RANSAC (MSAC)", ours(EuclideanModel, False)),
        ("ours LO-RANSAC", ours(EuclideanModel, True)),
    ],
    "similarity": [
        ("ours RANSAC (MSAC)", ours(SimilarityModel, False)),
        ("ours LO-RANSAC", ours(SimilarityModel, True)),
        ("cv2.estimateAffinePartial2D", cv_affine(True)),
    ],
    "affine": [
        ("ours RANSAC (MSAC)", ours(AffineModel, False)),
        ("ours LO-RANSAC", ours(AffineModel, True)),
        ("cv2.estimateAffine2D", cv_affine(False)),
    ],
    "homography": [
        ("ours RANSAC (MSAC)", ours(HomographyModel, False)),
        ("ours LO-RANSAC", ours(HomographyModel, True)),
        ("cv2.findHomography RANSAC", cv_homography(cv2.RANSAC)),
        ("cv2.findHomography USAC_MAGSAC", cv_homography(cv2.USAC_MAGSAC)),
    ],
    "fundamental": [
        ("ours RANSAC (MSAC)", ours(FundamentalModel, False)),
        ("ours LO-RANSAC", ours(FundamentalModel, True)),
        ("cv2.findFundamentalMat RANSAC", cv_fundamental(cv2.FM_RANSAC)),
        ("cv2.findFundamentalMat USAC_MAGSAC", cv_fundamental(cv2.USAC_MAGSAC)),
    ],
}


def transfer_error(model: str, m: np.ndarray, prob: dict) -> float:
    t = prob["truth"]
    if model == "fundamental":
        r = FundamentalModel._residuals_reference(m, prob["src_clean"][t], prob["clean"][t])
    else:
        d = apply(m, prob["src_clean"][t]) - prob["clean"][t]
        r = np.linalg.norm(d, axis=1)
    return float(np.sqrt(np.mean(r**2)))


def mean(values: list) -> float:
    return float(np.mean(values)) if values else float("nan")


def evaluate(model, n, noise, outliers, trials, *, collinear=False, base_seed=0, repeats=3):
    thr = max(1.0, 3.0 * math.sqrt(2.0) * noise)
    rows = {
        name: {"found": 0, "rec": [], "prec": [], "err": [], "ms": [], "cpu": []}
        for name, _ in METHODS[model]
    }
    for trial in range(trials):
        rng = np.random.default_rng(base_seed + 1000 * trial + 7)
        if model == "fundamental":
            prob = fundamental_problem(n, noise, outliers, rng)
        else:
            prob = planar_problem(model, n, noise, outliers, rng, collinear=collinear)
        for name, fn in METHODS[model]:
            dt = cpu = math.inf
            for _ in range(repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                m, inl = fn(prob["src"], prob["dst"], thr, trial)
                dt = min(dt, (time.perf_counter() - t0) * 1e3)
                cpu = min(cpu, (time.process_time() - c0) * 1e3)
            st = rows[name]
            st["ms"].append(dt)
            st["cpu"].append(cpu)
            if m is None or not np.isfinite(m).all():
                continue
            st["found"] += 1
            tp = np.sum(inl & prob["truth"])
            st["rec"].append(tp / max(prob["truth"].sum(), 1))
            st["prec"].append(tp / max(inl.sum(), 1))
            st["err"].append(transfer_error(model, m, prob))
    out = []
    for name, st in rows.items():
        out.append(
            (
                model,
                n,
                noise,
                outliers,
                collinear,
                name,
                st["found"],
                trials,
                mean(st["rec"]),
                mean(st["prec"]),
                mean(st["err"]),
                float(np.median(st["ms"])),
                float(np.median(st["cpu"])),
            )
        )
    return out


def print_table(rows):
    print(
        "| model | N | noise px | outliers | set | method | found | recall | precision "
        "| transfer err px | wall ms | cpu ms |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        model, n, noise, out, col, name, found, trials, rec, prec, err, ms, cpu = r
        print(
            f"| {model} | {n} | {noise:g} | {out:.0%} | {'near-collinear' if col else 'general'} "
            f"| {name} | {found}/{trials} | {rec:.3f} | {prec:.3f} | {err:.4g} | {ms:.2f} "
            f"| {cpu:.2f} |"
        )


def noiseless_exactness(trials: int) -> list[tuple[str, float]]:
    """Max abs error of the matrix (normalised) of the plain estimate on noiseless data."""
    out = []
    for name, cls in (
        ("translation", TranslationModel),
        ("euclidean", EuclideanModel),
        ("similarity", SimilarityModel),
        ("affine", AffineModel),
        ("homography", HomographyModel),
    ):
        worst = 0.0
        for t in range(trials):
            prob = planar_problem(name, 1000, 0.0, 0.0, np.random.default_rng(t))
            est = cls.estimate(prob["src"], prob["dst"])
            worst = max(worst, float(np.abs(est.matrix - prob["m"] / prob["m"][2, 2]).max()))
        out.append((name, worst))
    worst = 0.0
    for t in range(trials):
        prob = fundamental_problem(1000, 0.0, 0.0, np.random.default_rng(t))
        est = FundamentalModel.estimate(prob["src"], prob["dst"])
        worst = max(worst, transfer_error("fundamental", est.matrix, prob))
    out.append(("fundamental (RMS Sampson px)", worst))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="unused: correspondences are generated")
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--full", action="store_true", help="N x noise x outliers full grid (slow)")
    parser.add_argument("--targets-only", action="store_true")
    args = parser.parse_args()

    # warm up numba kernels and OpenCV
    warm = planar_problem("homography", 200, 1.0, 0.3, np.random.default_rng(0))
    for _, fn in METHODS["homography"] + METHODS["fundamental"]:
        fn(warm["src"], warm["dst"], 3.0, 0)

    print("## Noiseless estimates (1,000 points, no outliers): max |matrix error|\n")
    print("| model | max error |")
    print("|---|---|")
    for name, err in noiseless_exactness(args.trials):
        print(f"| {name} | {err:.2e} |")
    print()

    print("## Targets: homography, 1,000 points, 1 px noise, 30 % outliers\n")
    target_rows = evaluate("homography", 1000, 1.0, 0.3, max(args.trials, 10), base_seed=99)
    print_table(target_rows)
    by = {r[5]: r for r in target_rows}
    lo, cvr, mag = (
        by["ours LO-RANSAC"],
        by["cv2.findHomography RANSAC"],
        by["cv2.findHomography USAC_MAGSAC"],
    )
    print()
    print(
        f"- LO-RANSAC transfer error {lo[10]:.4f} px vs OpenCV RANSAC {cvr[10]:.4f} px "
        f"(target <=): {'met' if lo[10] <= cvr[10] else 'MISSED'}"
    )
    print(
        f"- vs USAC_MAGSAC {mag[10]:.4f} px: ratio {lo[10] / mag[10]:.3f} (target <= 1.10): "
        f"{'met' if lo[10] <= 1.10 * mag[10] else 'MISSED'}"
    )
    print(
        f"- LO-RANSAC inlier recall {lo[8]:.4f} (target >= 0.98): "
        f"{'met' if lo[8] >= 0.98 else 'MISSED'}"
    )
    for label, k in (("wall", 11), ("cpu", 12)):
        ratio = lo[k] / cvr[k]
        print(
            f"- runtime ({label}) {lo[k]:.2f} ms vs OpenCV RANSAC {cvr[k]:.2f} ms: ratio "
            f"{ratio:.2f} (target <= 2, issue 12): {'met' if ratio <= 2 else 'MISSED'}"
        )
    print()
    if args.targets_only:
        return

    if args.full:
        configs = list(itertools.product([100, 1000, 2000], [0.0, 1.0, 2.0], [0.0, 0.3, 0.5]))
    else:
        configs = [
            (1000, 0.0, 0.3),
            (1000, 1.0, 0.0),
            (1000, 1.0, 0.3),
            (1000, 2.0, 0.5),
            (100, 1.0, 0.3),
            (2000, 1.0, 0.3),
        ]
    rows = []
    for model in METHODS:
        for n, noise, out in configs:
            rows += evaluate(model, n, noise, out, args.trials)
        if model != "fundamental":
            rows += evaluate(model, 1000, 1.0, 0.3, args.trials, collinear=True)
    print("## All models\n")
    print_table(rows)


if __name__ == "__main__":
    main()
