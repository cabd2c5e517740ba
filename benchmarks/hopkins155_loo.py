"""Hopkins 155: choose SSC's geometric-kernel weight by leave-one-sequence-out.

Usage: python benchmarks/hopkins155_loo.py --data ../shared/data/hopkins155

Candidates are the SSC affinity alone and SSC plus an affine, homography or
fundamental-matrix ordered-residual kernel (`motion4d.segment.geometric_affinity`, Xu,
Cheong and Li, CVPR 2018 style kernel addition), or the mean of several of them
("affine+homography", "affine+homography+fundamental": the multi-model combination of
Xu et al.), for a grid of weights and neighbourhood sizes. For every sequence,
the candidate with the lowest mean misclassification on the other sequences is chosen
and scored on the held-out one; the table reports that leave-one-out mean beside
each candidate's in-sample mean (which is optimistic: it is tuned to these sequences).
Rows with the number of motions estimated use the relative eigengap of the SSC
affinity alone or of the combined one (then clustering the combined one). The
affinities are computed once per sequence (``--cache`` keeps them), so the grid is cheap.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from motion4d.io.hopkins import find_trajectory_files, read_hopkins
from motion4d.segment import misclassification_error, spectral_clustering
from motion4d.segment.geometric import geometric_affinity, knn_sparsify
from motion4d.segment.ssc import ssc_affinity
from motion4d.segment.subspace import eigengap_num_clusters

MODELS = ("affine", "homography", "fundamental")
COMBINED = ("affine+homography", "affine+homography+fundamental")
WEIGHTS = (0.0, 0.5, 1.0, 2.0, 4.0)
NEIGHBOURS = (5, 10, 20)


def _errors(seqs, ssc, geos, model, weight, k, estimate):
    out = []
    members = model.split("+") if weight else []
    for i, (s, a) in enumerate(zip(seqs, ssc, strict=True)):
        aff = a / a.max()
        for m in members:  # the mean of the members' kNN graphs, each scaled to 1
            g = geos[m][i]
            aff = aff + weight / len(members) * knn_sparsify(g, k) / max(g.max(), 1e-300)
        # the number of motions from the SSC affinity alone ("ssc") or the combined one
        num = {"": s.num_motions, "ssc": None, "combined": None}[estimate]
        if estimate:
            num = eigengap_num_clusters(a if estimate == "ssc" else aff)
        labels, _ = spectral_clustering(aff, num, rng=0)
        out.append((misclassification_error(s.labels, labels), num == s.num_motions))
    return np.array([e for e, _ in out]), np.array([c for _, c in out])


def _fmt(e: np.ndarray, three: np.ndarray) -> str:
    return f"{100 * e.mean():.2f} | {100 * e[~three].mean():.2f} | {100 * e[three].mean():.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data/hopkins155"))
    parser.add_argument(
        "--neighbours", type=int, nargs="+", default=list(NEIGHBOURS), help="knn grid"
    )
    parser.add_argument("--cache", type=Path, help="npz file to keep the affinities in")
    args = parser.parse_args()
    files = sorted(f for f in find_trajectory_files(args.data) if f.name.endswith("_truth.mat"))
    seqs = [read_hopkins(f) for f in files]
    three = np.array([s.num_motions == 3 for s in seqs])
    n = len(seqs)
    if args.cache is not None and args.cache.is_file():
        with np.load(args.cache) as data:
            ssc = [data[f"ssc_{i}"] for i in range(n)]
            geos = {m: [data[f"{m}_{i}"] for i in range(n)] for m in MODELS}
        print(f"{n} sequences from {args.data}; affinities from {args.cache}\n")
    else:
        t0 = time.perf_counter()
        ssc = [ssc_affinity(s.tracks.to_measurement_matrix()) for s in seqs]
        t1 = time.perf_counter()
        geos = {m: [geometric_affinity(s.tracks, model=m, rng=0) for s in seqs] for m in MODELS}
        t2 = time.perf_counter()
        print(
            f"{n} sequences from {args.data}; SSC affinity {(t1 - t0) / n:.3f} s, "
            f"{len(MODELS)} geometric kernels {(t2 - t1) / n:.3f} s per sequence (mean)\n"
        )
        if args.cache is not None:
            arrays = {f"ssc_{i}": a for i, a in enumerate(ssc)}
            arrays |= {f"{m}_{i}": g for m in MODELS for i, g in enumerate(geos[m])}
            np.savez_compressed(args.cache, **arrays)
    grid = [("", 0.0, 0)] + [
        (m, w, k) for m in MODELS + COMBINED for w in WEIGHTS[1:] for k in args.neighbours
    ]
    for estimate in ("", "ssc", "combined"):
        table = {c: _errors(seqs, ssc, geos, *c, estimate) for c in grid}
        title = {
            "": "given",
            "ssc": "estimated from the SSC affinity",
            "combined": "estimated from the combined affinity",
        }
        print(f"k {title[estimate]}:\n")
        print("| candidate | in-sample all % | 2 motions % | 3 motions % | wrong k |")
        print("|---|---|---|---|---|")
        for (m, w, k), (e, ok) in table.items():
            name = "ssc" if w == 0 else f"ssc + {w:g} {m} (knn {k})"
            print(f"| {name} | {_fmt(e, three)} | {int((~ok).sum())} |")
        loo, chosen, right = np.zeros(n), [], np.zeros(n, bool)
        for i in range(n):
            rest = np.arange(n) != i
            best = min(grid, key=lambda c: table[c][0][rest].mean())  # first wins a tie
            chosen.append(best)
            loo[i] = table[best][0][i]
            right[i] = table[best][1][i]
        picks = {c: chosen.count(c) for c in set(chosen)}
        print(
            f"| **leave-one-out** (choices: {picks}) | {_fmt(loo, three)} "
            f"| {int((~right).sum())} |\n"
        )


if __name__ == "__main__":
    main()
