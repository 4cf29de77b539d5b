#!/usr/bin/env python3
"""How a windowed rollout's errors change along the trajectory: the window results of
`rollout --steps N --results FILE` grouped by the window's first frame (averaged over the
trajectories), with the one-step error MSE1, MSE20 against constant velocity's, and the
kinetic energy's relative error at the window's end (mean, min-max).

On a decaying flow (TGV) one mean over all windows hides whether the model's error keeps
pace with the flow: the early windows hold most of the squared error, the late ones most
of the steps of a full-length rollout.
  python3 scripts/window_drift.py results/learning/tgv2d_test.json [MORE.json ...] \\
      [--results results/learning/tgv2d_test_window_drift.json]
Markdown on stdout, one table per file."""
import argparse
import json
import sys
from collections import defaultdict

from provenance import write_results


def drift(path):
    """Per window start: the windows' figures grouped and summarised."""
    try:
        with open(path) as f:
            data = json.load(f)["data"]
        windows = data["windows"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        sys.exit(f"{path}: not a rollout result file with windows ({e})")
    return {"file": path, "steps": windows[0]["steps"] if windows else 0,
            "by_start": by_start(windows)}


def by_start(windows):
    """The windows of a rollout result grouped by their first frame, in order: count, mean
    MSE1, MSE20 and constant velocity's MSE20, and the energy error at the end (mean,
    min-max)."""
    groups = defaultdict(list)
    for w in windows:
        groups[w["start"]].append(w)
    rows = []
    for start, ws in sorted(groups.items()):
        def mean(key):
            return sum(w[key] for w in ws) / len(ws)
        ekin = [w["ekin_end_error"] for w in ws]
        rows.append({
            "start": start,
            "windows": len(ws),
            "mse1": mean("mse1"),
            "mse20": mean("mse20"),
            "constant_velocity_mse20": mean("constant_velocity_mse20"),
            "ekin_end_error": {"mean": sum(ekin) / len(ekin), "min": min(ekin), "max": max(ekin)},
        })
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", help="rollout result files with windows")
    p.add_argument("--results", help="write the tables with their provenance here")
    a = p.parse_args()
    tables = [drift(f) for f in a.files]
    for t in tables:
        print(f"{t['file']} ({t['steps']}-step windows)\n")
        print("| first frame | windows | MSE1 | MSE20 | MSE20 / const. vel. | "
              "E_kin error at the end (range) |")
        print("|---|---|---|---|---|---|")
        for r in t["by_start"]:
            e = r["ekin_end_error"]
            ratio = r["mse20"] / r["constant_velocity_mse20"] if r["constant_velocity_mse20"] else float("nan")
            print(f"| {r['start']} | {r['windows']} | {r['mse1']:.2e} | {r['mse20']:.2e} | "
                  f"{ratio:.4f} | {100 * e['mean']:+.1f}% ({100 * e['min']:+.1f} to "
                  f"{100 * e['max']:+.1f}%) |")
        print()
    if a.results:
        write_results(a.results, {"tables": tables})


if __name__ == "__main__":
    main()
