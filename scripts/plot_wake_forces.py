#!/usr/bin/env python3
"""The drag and lift coefficients against time of every run of a `tradeoff --case wake`
results file (each run's `wake.filtered`: the forces' moving average over one acoustic
period), with the reference's bounds where the file names them.

    python3 scripts/plot_wake_forces.py results/tradeoff_turek.json results/tradeoff_turek_forces.png
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(src: str, dst: str) -> None:
    with open(src) as f:
        doc = json.load(f)
    runs = doc["data"]
    fig, (ax_d, ax_l) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for k, run in enumerate(runs):
        w = run["wake"]
        t = [h[0] for h in w["filtered"]]
        colour = f"C{k}"
        ax_d.plot(t, [h[1] for h in w["filtered"]], colour, lw=0.8, label=run["label"])
        ax_l.plot(t, [h[2] for h in w["filtered"]], colour, lw=0.8)
    ref = runs[0]["wake"]["reference"]
    for ax, key, name in ((ax_d, "drag_max", "C_D max"), (ax_l, "lift_max", "C_L max")):
        lo, hi = ref[key]
        ax.axhspan(lo, hi, color="k", alpha=0.15, label=f"Schaefer & Turek 2D-2 {name}")
        if key == "lift_max":
            ax.axhspan(-hi, -lo, color="k", alpha=0.15)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    ax_d.set_ylabel("C_D")
    ax_l.set_ylabel("C_L")
    ax_l.set_xlabel("t")
    filt = runs[0]["wake"].get("filter", 0.1)
    ax_d.set_title(f"Cylinder wake, Re = 100: forces on the disc (moving average over {filt:.3f})")
    fig.tight_layout()
    fig.savefig(dst, dpi=110)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: plot_wake_forces.py RESULTS.json OUT.png")
    main(sys.argv[1], sys.argv[2])
