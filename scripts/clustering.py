#!/usr/bin/env python3
"""Particle clustering in a rollout: the nearest-neighbour distance distribution (in units of
dx) and the mean neighbour count within 3 dx, of the predicted and the true particles, at
every `--every`-th frame of each trajectory in a `rollout --out DIR` predictions.npz.
A learned simulator whose particles bunch (GNS on TGV 2D: Toshev et al. 2024, Neural SPH)
shows it here long before its position error says why. Minimum-image distances in the
periodic box `--box` (all axes periodic), brute force (fine to a few thousand particles).
  python3 scripts/clustering.py runs/gns_tgv2d/test_full/predictions.npz --dx 0.02 \
      --results results/learning/tgv2d_test_full_clustering.json"""
import argparse
import sys

import numpy as np

from provenance import write_results


def nn_stats(p, box, dx):
    d = p[:, None, :] - p[None, :, :]
    d -= box * np.round(d / box)
    r = np.sqrt((d**2).sum(-1))
    np.fill_diagonal(r, np.inf)
    nn = r.min(1) / dx
    return {
        "nn_p5": float(np.percentile(nn, 5)),
        "nn_median": float(np.median(nn)),
        "neighbours_3dx": float((r < 3 * dx).sum(1).mean()),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("predictions")
    ap.add_argument("--dx", type=float, required=True)
    ap.add_argument("--box", type=float, nargs="+", default=[1.0, 1.0])
    ap.add_argument("--every", type=int, default=20)
    ap.add_argument("--results")
    a = ap.parse_args()
    try:
        z = np.load(a.predictions)
    except (OSError, ValueError) as e:
        sys.exit(f"{a.predictions}: {e}")
    keys = sorted(k for k in z.files if k.startswith("predicted_"))
    if not keys:
        sys.exit(f"{a.predictions}: no predicted_K array (write it with rollout --out)")
    box = np.asarray(a.box)
    out = []
    for k in keys:
        tr = k[len("predicted_"):]
        pred, true = z[k], z[f"truth_{tr}"]
        if pred.shape[-1] != len(box):
            sys.exit(f"{a.predictions}: {k} has dimension {pred.shape[-1]}, --box {len(box)}")
        frames = list(range(0, pred.shape[0], a.every)) + [pred.shape[0] - 1]
        rows = []
        for t in sorted(set(frames)):
            rows.append({"frame": t, "predicted": nn_stats(pred[t], box, a.dx),
                         "truth": nn_stats(true[t], box, a.dx)})
            p, q = rows[-1]["predicted"], rows[-1]["truth"]
            print(f"trajectory {tr} frame {t}: nearest neighbour / dx, 5th percentile and median: "
                  f"predicted {p['nn_p5']:.2f} {p['nn_median']:.2f}, true {q['nn_p5']:.2f} "
                  f"{q['nn_median']:.2f}; neighbours within 3 dx {p['neighbours_3dx']:.1f} "
                  f"against {q['neighbours_3dx']:.1f}")
        out.append({"trajectory": int(tr), "frames": rows})
    if a.results:
        write_results(a.results, {"predictions": a.predictions, "dx": a.dx, "box": a.box,
                                  "trajectories": out}, numpy=np.__version__)


if __name__ == "__main__":
    main()
