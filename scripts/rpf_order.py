#!/usr/bin/env python3
"""Order and flow of a reverse Poiseuille trajectory over time: when does the laminar,
layered particle arrangement break down?

    python3 scripts/rpf_order.py data/rpf2d_lb --results results/rpf2d_lb_order.json

For frames at the given times (default: every 5 time units, denser around t = 120) it
reports the RMS transverse velocity (zero for the laminar flow), the RMS deviation of u_x
from the analytic steady profile u = g/(2 nu) y_b (1 - y_b) in each band (y_b the
distance into the band of height 1; g and nu from the dataset's scene), the peak u_x,
and the nearest-neighbour distance in units of dx (mean, standard deviation, minimum:
1.000 with zero spread for particles still on the sheared lattice rows). Needs numpy and
scipy; writes the figures with the command, commit and machine, atomically.
"""

import argparse
import json
import os

import numpy as np
from scipy.spatial import cKDTree

from provenance import write_results


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", help="an mrflow dataset directory of an RPF scene")
    ap.add_argument("--times", default="0,10,25,50,75,100,110,115,118,120,122,124,126,"
                    "128,130,135,140,150,175,200")
    ap.add_argument("--results", required=True)
    a = ap.parse_args()
    meta = json.load(open(os.path.join(a.dataset, "metadata.json")))
    scene = meta["scene"]
    g = scene["body_force"]["magnitude"]
    nu = scene["fluid"]["viscosity"] / scene["fluid"]["density"]
    dx = meta["dx"]
    box = np.array(meta["box_hi"]) - np.array(meta["box_lo"])
    z = np.load(os.path.join(a.dataset, "trajectory.npz"))
    t, x, v = z["times"], z["positions"], z["velocities"]
    rows = []
    for want in [float(s) for s in a.times.split(",")]:
        i = min(int(np.searchsorted(t, want - 1e-9)), len(t) - 1)
        p = np.mod(x[i], box)
        half = box[1] / 2
        yb = np.where(p[:, 1] <= half, p[:, 1], p[:, 1] - half) / half
        sign = np.where(p[:, 1] <= half, 1.0, -1.0)
        u = sign * g / (2 * nu) * (yb * half) * (half - yb * half)
        d, _ = cKDTree(p, boxsize=box).query(p, k=2)
        nn = d[:, 1] / dx
        rows.append({
            "time": float(t[i]),
            "vy_rms": float(np.sqrt(np.mean(v[i, :, 1] ** 2))),
            "ux_profile_rms_error": float(np.sqrt(np.mean((v[i, :, 0] - u) ** 2))),
            "ux_peak": float(v[i, :, 0].max()),
            "ux_peak_analytic": float(g / (8 * nu) * half * half),
            "nearest_neighbour_dx": {"mean": float(nn.mean()), "std": float(nn.std()),
                                     "min": float(nn.min())},
        })
        r = rows[-1]
        print(f"t = {r['time']:6.1f}  vy rms {r['vy_rms']:.2e}  u_x error {r['ux_profile_rms_error']:.2e}"
              f"  peak {r['ux_peak']:.3f}  nn/dx {nn.mean():.3f} +- {nn.std():.4f} (min {nn.min():.3f})")
    write_results(a.results, rows, numpy=np.__version__)


if __name__ == "__main__":
    main()
