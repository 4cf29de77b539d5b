#!/usr/bin/env python3
"""Kinetic energy of a rollout against the truth's at every step: the ratio
E_pred(t) / E_true(t) of each trajectory in a `rollout --out DIR` predictions.npz, with
velocities the minimum-image differences of consecutive frames in the periodic box `--box`
(equal masses, so the ratio needs neither dt nor the mass), and its mean and range over the
trajectories every `--every` steps and at the last step. `rollout`'s own kinetic energy is
sampled with its Sinkhorn stride; this reads every step, including the last.
  python3 scripts/energy_curve.py runs/gns_tgv2d/test_full/predictions.npz \\
      --results results/learning/tgv2d_test_full_energy_curve.json"""
import argparse

import numpy as np

from provenance import write_results
from rollouts import frame_displacements, load_rollouts


def energy(x, box):
    return (frame_displacements(x, box).astype(np.float64) ** 2).sum(axis=(1, 2))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("predictions")
    ap.add_argument("--box", type=float, nargs="+", default=[1.0, 1.0])
    ap.add_argument("--every", type=int, default=20)
    ap.add_argument("--results")
    a = ap.parse_args()
    box = np.asarray(a.box)
    ratios = [energy(pred, box) / energy(true, box) for pred, true in load_rollouts(a.predictions, len(box))]
    steps = min(len(r) for r in ratios)
    r = np.array([x[:steps] for x in ratios])
    # ratio k is the velocity between rolled-out frames k and k + 1: step k + 1
    sampled = sorted(set(list(range(a.every - 1, steps, a.every)) + [steps - 1]))
    rows = []
    for s in sampled:
        col = r[:, s]
        rows.append({"step": s + 1, "mean": float(col.mean()), "min": float(col.min()),
                     "max": float(col.max()), "within_5_percent": int((np.abs(col - 1) <= 0.05).sum())})
        print(f"step {s + 1}: E_pred / E_true {col.mean():.3f} ({col.min():.3f} - {col.max():.3f}), "
              f"{rows[-1]['within_5_percent']} of {len(col)} within 5%")
    worst = np.abs(r - 1).max(axis=0)
    if a.results:
        write_results(a.results, {"predictions": a.predictions, "box": a.box, "trajectories": len(r),
                                  "steps": steps + 1, "sampled": rows,
                                  "mean_abs_error_over_steps": float(np.abs(r.mean(0) - 1).mean()),
                                  "worst_abs_error_per_step": [float(w) for w in worst]},
                      numpy=np.__version__)


if __name__ == "__main__":
    main()
