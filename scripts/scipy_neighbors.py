#!/usr/bin/env python3
"""The scipy reference of `bench neighbors`: cKDTree on uniform random points in the
periodic unit square, cutoff 3/sqrt(N), directed pairs (both directions, no self pairs),
the median and range of repeated builds + queries. Writes a result file with the command,
commit and machine, like the mrflow binaries.

    pip install scipy numpy
    python3 scripts/scipy_neighbors.py --results results/scipy_neighbors.json
"""
import argparse
import time

import numpy as np
import scipy
from scipy.spatial import cKDTree

from provenance import write_results


def search(points, r):
    tree = cKDTree(points, boxsize=[1.0, 1.0])
    pairs = tree.query_pairs(r, output_type="ndarray")
    # directed CSR by receiver, as mrflow's NeighborList
    senders = np.concatenate([pairs[:, 0], pairs[:, 1]])
    receivers = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.argsort(receivers, kind="stable")
    return senders[order], receivers[order]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", default="3200,100000,1000000")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--results", default="results/scipy_neighbors.json")
    a = ap.parse_args()
    rng = np.random.default_rng(2024)
    rows = []
    for n in [int(x) for x in a.n.split(",")]:
        pts = rng.random((n, 2))
        r = 3.0 / np.sqrt(n)
        search(pts, r)  # warm-up
        ms = []
        for _ in range(a.repeats):
            t = time.perf_counter()
            s, _ = search(pts, r)
            ms.append((time.perf_counter() - t) * 1e3)
        ms.sort()
        rows.append({"n": n, "method": "scipy cKDTree", "edges": int(len(s)),
                     "ms": {"median": ms[len(ms) // 2], "min": ms[0], "max": ms[-1],
                            "repeats": len(ms)}})
        print(f"| {n} | scipy cKDTree | {len(s)} | {ms[len(ms)//2]:.2f} ({ms[0]:.2f}-{ms[-1]:.2f}) |")
    write_results(a.results, rows, scipy=scipy.__version__, numpy=np.__version__)


if __name__ == "__main__":
    main()
