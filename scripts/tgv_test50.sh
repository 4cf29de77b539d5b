#!/usr/bin/env bash
# scripts/tgv_test50.sh [RUN]: a TGV 2D model (default runs/gns_tgv2d) on the full family's
# 50 test trajectories (issue 11, point 5): generates (or resumes) the test split of
# configs/families/tgv2d_test50.yaml into data/tgv2d_test50, then rolls the run out on it
# with LagrangeBench's protocol (every 20-step window), without and with the shift
# (A = 0.03), and at full length with the shift on all 50 and without it on the first
# $NO_SHIFT_TRAJECTORIES (default 10: without the shift the particles bunch, the graphs
# grow 7x and a full-length rollout takes about 80 s here), reads the full-length kinetic
# energy at every step and splits it into vortex and jitter, and measures the kinematic
# baselines on the same windows. Result files:
# results/learning/tgv2d_test50{,_shift}{,_full}.json, *_full_energy_curve.json,
# *_full_mode_energy.json, tgv2d_test50_baselines.json, results/family_tgv2d_test50.json.
# Binaries: $BIN (default target/ci). A step whose result file exists is skipped, so the
# script resumes.
set -euo pipefail
BIN=${BIN:-target/ci}
RUN=${1:-runs/gns_tgv2d}
DATA=data/tgv2d_test50
OUT=results/learning
if [ ! -f results/family_tgv2d_test50.json ] || ! grep -q '"outcome": "complete"' results/family_tgv2d_test50.json; then
  resume=()
  [ -e "$DATA/family.json" ] && resume=(--resume)
  "$BIN/family" configs/families/tgv2d_test50.yaml --out "$DATA" "${resume[@]}" --quiet \
    --results results/family_tgv2d_test50.json
fi
NO_SHIFT_TRAJECTORIES=${NO_SHIFT_TRAJECTORIES:-10}
for variant in "" _shift; do
  shift_args=()
  full_args=(--trajectories "$NO_SHIFT_TRAJECTORIES")
  if [ "$variant" = _shift ]; then
    shift_args=(--shift-strength 0.03)
    full_args=()
  fi
  if [ ! -f "$OUT/tgv2d_test50$variant.json" ]; then
    "$BIN/rollout" "$RUN" --data "$DATA" --split test --steps 20 --metrics-stride 5 --quiet \
      "${shift_args[@]}" --out "$RUN/test50_windows$variant" --results "$OUT/tgv2d_test50$variant.json"
  fi
  if [ ! -f "$OUT/tgv2d_test50${variant}_full.json" ]; then
    "$BIN/rollout" "$RUN" --data "$DATA" --split test --metrics-stride 20 --quiet \
      "${shift_args[@]}" "${full_args[@]}" --out "$RUN/test50_full$variant" \
      --results "$OUT/tgv2d_test50${variant}_full.json"
  fi
  python3 scripts/energy_curve.py "$RUN/test50_full$variant/predictions.npz" \
    --results "$OUT/tgv2d_test50${variant}_full_energy_curve.json"
  python3 scripts/mode_energy.py "$RUN/test50_full$variant/predictions.npz" \
    --results "$OUT/tgv2d_test50${variant}_full_mode_energy.json"
done
[ -f "$OUT/tgv2d_test50_baselines.json" ] ||
  python3 scripts/kinematic_baselines.py "$DATA" --split test --results "$OUT/tgv2d_test50_baselines.json"
