#!/usr/bin/env python3
"""Where a TGV 2D rollout's kinetic energy sits: in the vortex or in particle jitter.

The energy ratio E_pred / E_true of `energy_curve.py` can be right for the wrong reason: a
vortex that decays too fast and particle-scale jitter that the truth does not have add up.
This splits the velocity field of every frame of a `rollout --out DIR` predictions.npz
(velocity: the minimum-image difference of consecutive frames, at the midpoint; equal
masses) into its projection on the Taylor-Green mode of `configs/scenes/tgv2d.yaml`,
u = -A cos(2 pi x) sin(2 pi y), v = A sin(2 pi x) cos(2 pi y) (least squares over the
particles, so A is exact for a field of that shape on any particle set), and the rest:

  E = E_mode + E_residual,  E_mode = A^2 sum |phi_k|^2,  E_residual = sum |v_k - A phi_k|^2.

It reports, every `--every` steps and at the last, over the trajectories (mean, min-max):
the amplitude ratio A_pred / A_true, E_mode,pred / E_mode,true, E_residual,pred /
E_residual,true, the residual's share of each energy, both energies (sums of squared
frame-to-frame displacements) and the residual's rms displacement per component.
  python3 scripts/mode_energy.py runs/gns_tgv2d/test_full/predictions.npz \\
      --results results/learning/tgv2d_test_full_mode_energy.json
  python3 scripts/mode_energy.py --self-test   # the split on fields with known parts"""
import argparse
import sys

import numpy as np

from provenance import write_results
from rollouts import frame_displacements, load_rollouts


def split(x, box):
    """Amplitude, mode energy and residual energy of every frame-to-frame velocity of the
    positions `x` `[T, N, 2]` in the periodic box `box` (`[2]`): three arrays `[T - 1]`."""
    d = frame_displacements(x, box)
    mid = x[:-1] + 0.5 * d
    X, Y = 2 * np.pi * mid[..., 0] / box[0], 2 * np.pi * mid[..., 1] / box[1]
    phi = np.stack([-np.cos(X) * np.sin(Y), np.sin(X) * np.cos(Y)], -1)
    norm = (phi * phi).sum((1, 2))
    amp = (d * phi).sum((1, 2)) / norm
    residual = ((d - amp[:, None, None] * phi) ** 2).sum((1, 2))
    return amp, amp**2 * norm, residual


def self_test():
    """A pure mode on random particles is all mode; a mode plus independent jitter of
    known variance has that variance as its residual (to the sampling error)."""
    rng = np.random.default_rng(0)
    box = np.array([1.0, 1.0])
    n, a, dt = 2500, 0.01, 1.0
    p0 = rng.random((n, 2))
    X, Y = 2 * np.pi * p0[:, 0], 2 * np.pi * p0[:, 1]
    # one Euler step of the mode: its velocity is the mode at p0; the midpoint moves the
    # sample a little, so the check is to the size of a * (a * 2 pi)
    v = a * np.stack([-np.cos(X) * np.sin(Y), np.sin(X) * np.cos(Y)], -1)
    x = np.stack([p0, (p0 + v * dt) % 1.0])
    amp, mode, res = split(x, box)
    assert abs(amp[0] / a - 1) < 0.02, amp
    assert res[0] / mode[0] < 0.02, (res, mode)
    # a particle crossing the periodic seam moves by its velocity, not by a box length
    assert np.any(np.abs(x[1] - x[0]) > 0.5)
    amp_w, _, _ = split(x - np.floor(x), box)
    assert abs(amp_w[0] - amp[0]) < 1e-12, (amp_w, amp)
    # jitter of variance s^2 per component
    s = 0.004
    jitter = s * rng.standard_normal((n, 2))
    x = np.stack([p0, (p0 + v * dt + jitter) % 1.0])
    amp, mode, res = split(x, box)
    expected = 2 * n * s**2
    assert abs(res[0] / expected - 1) < 0.1, (res, expected)
    assert abs(amp[0] / a - 1) < 0.03, amp
    print("self-test: mode and jitter recovered (amplitude to 3%, residual energy to 10%)")


def stats(v):
    return {"mean": float(np.mean(v)), "min": float(np.min(v)), "max": float(np.max(v))}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("predictions", nargs="?")
    ap.add_argument("--box", type=float, nargs=2, default=[1.0, 1.0])
    ap.add_argument("--every", type=int, default=20)
    ap.add_argument("--results")
    ap.add_argument("--self-test", action="store_true")
    a = ap.parse_args()
    if a.self_test:
        self_test()
        return
    if not a.predictions:
        sys.exit("give a predictions.npz (or --self-test)")
    box = np.asarray(a.box)
    rollouts = load_rollouts(a.predictions, 2)
    per = [(split(p.astype(np.float64), box), split(t.astype(np.float64), box)) for p, t in rollouts]
    steps = min(len(p[0][0]) for p in per)
    n_particles = rollouts[0][0].shape[1]
    sampled = sorted(set(list(range(a.every - 1, steps, a.every)) + [steps - 1]))
    rows = []
    for s in sampled:
        ap_, mp, rp = (np.array([p[0][i][s] for p in per]) for i in range(3))
        at, mt, rt = (np.array([p[1][i][s] for p in per]) for i in range(3))
        row = {"step": s + 1, "amplitude_ratio": stats(ap_ / at), "mode_energy_ratio": stats(mp / mt),
               "residual_energy_ratio": stats(rp / rt), "residual_share_pred": stats(rp / (mp + rp)),
               "residual_share_true": stats(rt / (mt + rt)), "energy_ratio": stats((mp + rp) / (mt + rt)),
               # sums over the particles of squared frame-to-frame displacements
               "residual_energy_pred": stats(rp), "residual_energy_true": stats(rt),
               "mode_energy_pred": stats(mp), "mode_energy_true": stats(mt),
               "residual_rms_per_component_pred": stats(np.sqrt(rp / (2 * n_particles))),
               "residual_rms_per_component_true": stats(np.sqrt(rt / (2 * n_particles)))}
        rows.append(row)
        print(f"step {s + 1:3d}: amplitude {row['amplitude_ratio']['mean']:.3f}, mode energy "
              f"{row['mode_energy_ratio']['mean']:.3f}, residual energy {row['residual_energy_ratio']['mean']:.1f}x "
              f"the truth's; residual share {row['residual_share_pred']['mean']:.3f} (truth "
              f"{row['residual_share_true']['mean']:.3f}); total {row['energy_ratio']['mean']:.3f}")
    if a.results:
        write_results(a.results, {"predictions": a.predictions, "box": a.box, "trajectories": len(per),
                                  "sampled": rows}, numpy=np.__version__)


if __name__ == "__main__":
    main()
