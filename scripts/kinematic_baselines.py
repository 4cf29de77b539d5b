#!/usr/bin/env python3
"""Kinematic baselines on LagrangeBench's windows of a family split: constant velocity
(the baseline `rollout` reports) and constant acceleration, both from the last input frames
of each window and integrated as the learned simulator integrates (semi-implicit Euler in
frame units: v += a, x += v), with LagrangeBench's MSE (squared minimum-image error, a mean
over particles and axes) averaged over the first 5 and 20 steps of each window, then over
the windows. Windows as `rollout --steps N` cuts them: `input + N` frames, back to back from
frame 0 of each trajectory. Periodic box from each trajectory's metadata.
  python3 scripts/kinematic_baselines.py data/rpf2d_transient_small --split test \
      --results results/learning/rpf2d_transient_test_baselines.json"""
import argparse
import glob
import json
import os
import sys

import numpy as np

from provenance import write_results


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("family", help="family directory (its mrflow/SPLIT/NNNNN/ trajectories)")
    ap.add_argument("--split", default="test")
    ap.add_argument("--input-frames", type=int, default=6)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--results")
    a = ap.parse_args()
    dirs = sorted(glob.glob(os.path.join(a.family, "mrflow", a.split, "[0-9]*")))
    if not dirs:
        sys.exit(f"{a.family}: no trajectories under mrflow/{a.split}/")
    if a.input_frames < 3 or a.steps < 5:
        sys.exit("--input-frames must be at least 3 (an acceleration) and --steps at least 5")
    length = a.input_frames + a.steps
    rows = []
    for d in dirs:
        try:
            meta = json.load(open(os.path.join(d, "metadata.json")))
            box = np.array(meta["box_hi"], dtype=np.float64) - np.array(meta["box_lo"], dtype=np.float64)
            periodic = np.array(meta["periodic"], dtype=bool)
            x = np.load(os.path.join(d, "trajectory.npz"))["positions"].astype(np.float64)
        except (OSError, KeyError, ValueError) as e:
            sys.exit(f"{d}: {type(e).__name__} {e}")

        def wrap(v):
            return np.where(periodic, (v + box / 2) % box - box / 2, v)

        k = np.arange(1, a.steps + 1, dtype=np.float64)[:, None, None]
        for s in range(0, x.shape[0] - length + 1, length):
            w = x[s : s + length]
            last = a.input_frames - 1
            v = wrap(w[last] - w[last - 1])
            acc = v - wrap(w[last - 1] - w[last - 2])
            target = w[a.input_frames :]
            row = {"trajectory": os.path.basename(d), "start": s}
            for name, pred in (
                ("constant_velocity", w[last] + k * v),
                ("constant_acceleration", w[last] + k * v + 0.5 * k * (k + 1) * acc),
            ):
                e = (wrap(pred - target) ** 2).mean(axis=(1, 2))
                row[name + "_mse5"] = float(e[:5].mean())
                row[name + f"_mse{a.steps}"] = float(e.mean())
            rows.append(row)
    if not rows:
        sys.exit(f"{a.family}: no {a.split} trajectory has {length} frames")
    keys = [k for k in rows[0] if k.startswith("constant")]
    data = {
        "split": a.split,
        "windows": len(rows),
        "trajectories": len(dirs),
        **{k: float(np.mean([r[k] for r in rows])) for k in keys},
        "per_window": rows,
    }
    for k in keys:
        print(f"{k}: {data[k]:.3e}")
    if a.results:
        write_results(a.results, data, numpy=np.__version__)


if __name__ == "__main__":
    main()
