#!/usr/bin/env bash
# scripts/tgv_test50.sh [RUN]: a TGV 2D model (default runs/gns_tgv2d) on the full family's
# 50 test trajectories (issue 11, point 5): generates (or resumes) the test split of
# configs/families/tgv2d_test50.yaml into data/tgv2d_test50, then rolls the run out on it
# with LagrangeBench's protocol (every 20-step window) and at full length, without and with
# the shift (A = 0.03), reads the full-length kinetic energy at every step, and measures
# the kinematic baselines on the same windows. Result files:
# results/learning/tgv2d_test50{,_shift}{,_full}.json, *_full_energy_curve.json,
# tgv2d_test50_baselines.json, results/family_tgv2d_test50.json. Binaries: $BIN (default
# target/ci). A step whose result file exists is skipped, so the script resumes.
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
for variant in "" _shift; do
  shift_args=()
  [ "$variant" = _shift ] && shift_args=(--shift-strength 0.03)
  if [ ! -f "$OUT/tgv2d_test50$variant.json" ]; then
    "$BIN/rollout" "$RUN" --data "$DATA" --split test --steps 20 --metrics-stride 5 --quiet \
      "${shift_args[@]}" --out "$RUN/test50_windows$variant" --results "$OUT/tgv2d_test50$variant.json"
  fi
  if [ ! -f "$OUT/tgv2d_test50${variant}_full.json" ]; then
    "$BIN/rollout" "$RUN" --data "$DATA" --split test --metrics-stride 20 --quiet \
      "${shift_args[@]}" --out "$RUN/test50_full$variant" --results "$OUT/tgv2d_test50${variant}_full.json"
  fi
  python3 scripts/energy_curve.py "$RUN/test50_full$variant/predictions.npz" \
    --results "$OUT/tgv2d_test50${variant}_full_energy_curve.json"
done
[ -f "$OUT/tgv2d_test50_baselines.json" ] ||
  python3 scripts/kinematic_baselines.py "$DATA" --split test --results "$OUT/tgv2d_test50_baselines.json"
