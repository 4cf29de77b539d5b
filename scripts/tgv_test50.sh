#!/usr/bin/env bash
# scripts/tgv_test50.sh [RUN]: a TGV 2D model (default runs/gns_tgv2d) on the full family's
# 50 test trajectories (issue 11, point 5): generates (or resumes) the test split of
# configs/families/tgv2d_test50.yaml into data/tgv2d_test50, then rolls the run out on it
# with LagrangeBench's protocol (every 20-step window, kinetic energy and Sinkhorn every
# 5th step), at full length with the shift (A = 0.03) on all 50 and without it on the
# first $NO_SHIFT_TRAJECTORIES (default 10: without the shift the particles bunch, the
# graphs grow 7x and a full-length rollout takes about 80 s here), reads the full-length
# kinetic energy at every step and splits it into vortex and jitter, and measures the
# kinematic baselines on the same windows. The full-length rollouts sample the Sinkhorn
# divergence every 40th step and the windows every 5th: at 2,500 particles one
# evaluation takes seconds here, and the 200 windows' 800 took most of an hour.
# SHIFT_WINDOWS=1 also rolls the windows out with the shift (another hour).
# WINDOWS_METRICS_STRIDE (default 5) and FULL_METRICS_STRIDE (default 40) set those strides;
# a session that must also generate the family can take 20 and 119 (one Sinkhorn a window,
# one a trajectory: the full-length energy curve is read from the predictions at every step
# whatever the stride).
# Result files (NAME: $NAME, default tgv2d_test50; another run needs its own, e.g.
# NAME=tgv2d_jitter_test50): results/learning/NAME{,_shift}.json, NAME{,_shift}_full.json,
# *_full_energy_curve.json, *_full_mode_energy.json, NAME_window_drift.json,
# tgv2d_test50_baselines.json (the data's, for every run), results/family_tgv2d_test50.json.
# Binaries: $BIN (default target/ci). A step whose result file exists is skipped, so the
# script resumes.
set -euo pipefail
BIN=${BIN:-target/ci}
RUN=${1:-runs/gns_tgv2d}
DATA=data/tgv2d_test50
OUT=results/learning
NAME=${NAME:-tgv2d_test50}
NO_SHIFT_TRAJECTORIES=${NO_SHIFT_TRAJECTORIES:-10}
WINDOWS_METRICS_STRIDE=${WINDOWS_METRICS_STRIDE:-5}
FULL_METRICS_STRIDE=${FULL_METRICS_STRIDE:-40}
if [ ! -f results/family_tgv2d_test50.json ] || ! grep -q '"outcome": "complete"' results/family_tgv2d_test50.json; then
  resume=()
  [ -e "$DATA/family.json" ] && resume=(--resume)
  "$BIN/family" configs/families/tgv2d_test50.yaml --out "$DATA" "${resume[@]}" --quiet \
    --results results/family_tgv2d_test50.json
fi
windows() { # VARIANT [ROLLOUT ARGS...]
  local variant=$1
  shift
  [ -f "$OUT/${NAME}$variant.json" ] ||
    "$BIN/rollout" "$RUN" --data "$DATA" --split test --steps 20 --metrics-stride "$WINDOWS_METRICS_STRIDE" --quiet \
      "$@" --out "$RUN/test50_windows$variant" --results "$OUT/${NAME}$variant.json"
}
full() { # VARIANT [ROLLOUT ARGS...]
  local variant=$1
  shift
  [ -f "$OUT/${NAME}${variant}_full.json" ] ||
    "$BIN/rollout" "$RUN" --data "$DATA" --split test --metrics-stride "$FULL_METRICS_STRIDE" --quiet \
      "$@" --out "$RUN/test50_full$variant" --results "$OUT/${NAME}${variant}_full.json"
  python3 scripts/energy_curve.py "$RUN/test50_full$variant/predictions.npz" \
    --results "$OUT/${NAME}${variant}_full_energy_curve.json" >/dev/null
  python3 scripts/mode_energy.py "$RUN/test50_full$variant/predictions.npz" \
    --results "$OUT/${NAME}${variant}_full_mode_energy.json" >/dev/null
}
windows ""
full _shift --shift-strength 0.03
[ -f "$OUT/tgv2d_test50_baselines.json" ] ||
  python3 scripts/kinematic_baselines.py "$DATA" --split test --results "$OUT/tgv2d_test50_baselines.json"
full "" --trajectories "$NO_SHIFT_TRAJECTORIES"
[ "${SHIFT_WINDOWS:-0}" = 1 ] && windows _shift --shift-strength 0.03
python3 scripts/window_drift.py "$OUT/${NAME}.json" --results "$OUT/${NAME}_window_drift.json"
