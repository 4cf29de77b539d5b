#!/usr/bin/env python3
"""The table of the training recipe's ablations (issue 11, point 3) from the result files
scripts/ablations.sh writes (results/learning/ablations/NAME_{train,test,full}.json):
per variant the change, the training budget, the test windows' MSE5/MSE20 against
constant velocity, and the full-length rollouts' kinetic energy against the truth's, and
where NAME_mode.json exists the same energy split (scripts/mode_energy.py): the vortex's
amplitude against the truth's at step 40 and the particle jitter's energy against the
truth's at the last step.
Markdown on stdout; --json FILE also writes the table with the files it was read from."""
import argparse
import glob
import json
import os
import subprocess
import sys

from provenance import write_results
from window_drift import by_start



def variants():
    """The variants of scripts/ablations.sh, in its order, with their changes."""
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "ablations.sh")
    out = subprocess.run(["bash", script, "--list"], check=True, capture_output=True,
                         text=True).stdout
    return {name: sets.split() for name, _, sets in
            (line.partition("\t") for line in out.splitlines() if line)}


def load(path):
    with open(path) as f:
        return json.load(f)


def energy_ratio_at(windows, step):
    """Predicted over true kinetic energy at `step` of each full-length rollout."""
    out = []
    for w in windows:
        for s, pred, true in w["kinetic_energy"]:
            if s == step:
                out.append(pred / true)
    return out


def row(name, d, sets):
    tr = load(f"{d}/{name}_train.json")
    test = load(f"{d}/{name}_test.json")
    te = test["data"]
    fu = load(f"{d}/{name}_full.json")["data"]
    last = max(s for s, _, _ in fu["windows"][0]["kinetic_energy"])
    ratios = energy_ratio_at(fu["windows"], last)
    return {
        "name": name,
        "set": sets,
        "steps": tr["data"]["state"]["step"],
        "wall_s": tr["data"]["state"]["wall_s"],
        "windows": te["n_windows"],
        "mse5": te["mse5"]["mean"],
        "mse20": te["mse20"]["mean"],
        "mse20_max": te["mse20"]["max"],
        "constant_velocity_mse20": te["constant_velocity_mse20"]["mean"],
        "full_mse_all": fu["mse_all"]["mean"],
        "full_ekin_step": last,
        "full_ekin_ratio_mean": sum(ratios) / len(ratios),
        "full_ekin_ratio_range": [min(ratios), max(ratios)],
        "commit": test["commit"],
        **last_windows(te),
        **mode_split(d, name),
    }


def last_windows(te):
    """The windows that start last (scripts/window_drift.py): their MSE20 over constant
    velocity's and the kinetic energy's relative error at their end, mean over the
    trajectories."""
    last = by_start(te["windows"])[-1]
    return {
        "last_window_start": last["start"],
        "last_window_mse20_over_constant_velocity": last["mse20"] / last["constant_velocity_mse20"],
        "last_window_ekin_end_error": last["ekin_end_error"]["mean"],
    }


def mode_split(d, name):
    """The vortex amplitude over the truth's at step 40 (later, the jitter contaminates
    the projection) and the jitter energy over the truth's at the last step."""
    path = f"{d}/{name}_mode.json"
    if not os.path.exists(path):
        return {}
    sampled = load(path)["data"]["sampled"]
    early = next((r for r in sampled if r["step"] >= 40), sampled[-1])
    return {
        "amplitude_step": early["step"],
        "vortex_amplitude_ratio": early["amplitude_ratio"]["mean"],
        "mode_step": sampled[-1]["step"],
        "jitter_energy_ratio": sampled[-1]["residual_energy_ratio"]["mean"],
    }


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--dir", default="results/learning/ablations")
    p.add_argument("--json", help="also write the table to this file")
    a = p.parse_args()
    known = variants()
    names = [n for n in known if os.path.exists(f"{a.dir}/{n}_full.json")]
    unknown = sorted(
        os.path.basename(f)[: -len("_full.json")]
        for f in glob.glob(f"{a.dir}/*_full.json")
        if os.path.basename(f)[: -len("_full.json")] not in known
    )
    if unknown:
        sys.exit(f"{a.dir}: results of variants scripts/ablations.sh does not define: {unknown}")
    if not names:
        sys.exit(f"{a.dir}: no ablation result (NAME_full.json); run scripts/ablations.sh")
    rows = [row(n, a.dir, known[n]) for n in names]
    print("| variant | change | steps | train min | MSE5 | MSE20 (max) | MSE20 / const. vel. | "
          "last windows: MSE20 / const. vel., E_kin error | full-length MSE_all | E_kin / truth at the end (range) | vortex amplitude / truth (step), jitter energy / truth at the end |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        change = ", ".join(r["set"]) or "(the shipped recipe)"
        lo, hi = r["full_ekin_ratio_range"]
        print(f"| {r['name']} | {change} | {r['steps']} | {r['wall_s'] / 60:.1f} | "
              f"{r['mse5']:.2e} | {r['mse20']:.2e} ({r['mse20_max']:.2e}) | "
              f"{r['mse20'] / r['constant_velocity_mse20']:.4f} | "
              f"{r['last_window_mse20_over_constant_velocity']:.2f}, "
              f"{100 * r['last_window_ekin_end_error']:+.0f}% (from {r['last_window_start']}) | "
              f"{r['full_mse_all']:.2e} | "
              f"{r['full_ekin_ratio_mean']:.2f} ({lo:.2f}-{hi:.2f}) at step {r['full_ekin_step']} | "
              + (f"{r['vortex_amplitude_ratio']:.2f} ({r['amplitude_step']}), {r['jitter_energy_ratio']:.0f}x at step {r['mode_step']} |"
                 if "mode_step" in r else "- |"))
    if a.json:
        write_results(a.json, {"source": a.dir, "rows": rows})

if __name__ == "__main__":
    main()
