#!/usr/bin/env bash
# scripts/ablations.sh [NAME...]: the training recipe's ablations (issue 11, point 3).
# Each trains configs/train/gns_tgv2d_ablation.yaml with one key changed, then rolls the
# run out on the test split of data/tgv2d_ablation twice: all 20-step windows
# (LagrangeBench's protocol) and the full length from the first frames (stability).
# Result files: results/learning/ablations/NAME_{train,test,full,mode}.json (mode: the
# full-length energy split into vortex and jitter, scripts/mode_energy.py); the table of
# the note and of docs/experiments.md: python3 scripts/ablation_table.py.
# Binaries: $BIN (default target/ci); runs under runs/ablations/NAME. Resumes: a variant
# whose full-length result exists is skipped. --list prints each variant and its changes
# (tab-separated, in order) and exits: scripts/ablation_table.py reads them from there.
set -euo pipefail
BIN=${BIN:-target/ci}
CONFIG=configs/train/gns_tgv2d_ablation.yaml
OUT=results/learning/ablations
declare -A SETS=(
  [base]=""
  [no_pushforward]="data.pushforward=null"
  [no_warmup]="optimizer.warmup_steps=0"
  [noise_1e-4]="data.noise_std=1.0e-4"
  [noise_1e-3]="data.noise_std=1.0e-3"
  [clip_1]="optimizer.grad_clip_norm=1.0"
  [batch_2]="data.batch_size=2"
  [accelerations]="data.input_accelerations=4"
  [combined]="optimizer.warmup_steps=0 data.noise_std=1.0e-3 optimizer.grad_clip_norm=1.0"
  [combined_accel]="optimizer.warmup_steps=0 data.noise_std=1.0e-3 optimizer.grad_clip_norm=1.0 data.input_accelerations=4"
  [correct_0.1]="data.noise_position_correction=0.1"
  [correct_0.3]="data.noise_position_correction=0.3"
  [correct_1]="data.noise_position_correction=1.0"
  [base_seed1]="seed=1"
  [base_seed2]="seed=2"
  [correct_0.3_seed1]="data.noise_position_correction=0.3 seed=1"
  [jitter_c0.3_seed1]="data.noise_position_jitter=2.0e-3 data.noise_position_correction=0.3 seed=1"
  [jitter_c0.3]="data.noise_position_jitter=2.0e-3 data.noise_position_correction=0.3"
  [jitter_c1]="data.noise_position_jitter=2.0e-3 data.noise_position_correction=1.0"
  [jitter_c0.3_noise_1e-4]="data.noise_position_jitter=2.0e-3 data.noise_position_correction=0.3 data.noise_std=1.0e-4"
  [speed_noise]="data.noise_follows_speed=true"
  [speed_noise_seed1]="data.noise_follows_speed=true seed=1"
  [speed_noise_jitter_c0.3]="data.noise_follows_speed=true data.noise_position_jitter=2.0e-3 data.noise_position_correction=0.3"
)
ORDER=(base no_pushforward no_warmup noise_1e-4 noise_1e-3 clip_1 batch_2 accelerations combined combined_accel
  correct_0.1 correct_0.3 correct_1 base_seed1 jitter_c0.3 jitter_c1 jitter_c0.3_noise_1e-4
  base_seed2 correct_0.3_seed1 jitter_c0.3_seed1 speed_noise speed_noise_seed1 speed_noise_jitter_c0.3)
if [ "${1:-}" = --list ]; then
  for name in "${ORDER[@]}"; do printf '%s\t%s\n' "$name" "${SETS[$name]}"; done
  exit 0
fi
names=("$@")
[ ${#names[@]} -eq 0 ] && names=("${ORDER[@]}")
mkdir -p "$OUT" runs/ablations
for name in "${names[@]}"; do
  [ -v "SETS[$name]" ] || { echo "unknown ablation '$name' (known: ${ORDER[*]})" >&2; exit 2; }
  run=runs/ablations/$name
  if [ -f "$OUT/${name}_full.json" ]; then
    [ -f "$OUT/${name}_mode.json" ] ||
      python3 scripts/mode_energy.py "$run/test_full/predictions.npz" --results "$OUT/${name}_mode.json" >/dev/null
    echo "$name: done"
    continue
  fi
  sets=()
  for kv in ${SETS[$name]}; do sets+=(--set "$kv"); done
  echo "$name: training ($(date -u +%H:%M:%S))"
  if [ -f "$run/config.yaml" ]; then
    "$BIN/train" --out "$run" --resume --quiet --results "$OUT/${name}_train.json"
  else
    "$BIN/train" "$CONFIG" --out "$run" "${sets[@]}" --quiet --results "$OUT/${name}_train.json"
  fi
  echo "$name: rolling out ($(date -u +%H:%M:%S))"
  "$BIN/rollout" "$run" --split test --steps 20 --metrics-stride 5 --quiet \
    --out "$run/test_windows" --results "$OUT/${name}_test.json"
  "$BIN/rollout" "$run" --split test --metrics-stride 5 --quiet \
    --out "$run/test_full" --results "$OUT/${name}_full.json"
  python3 scripts/mode_energy.py "$run/test_full/predictions.npz" --results "$OUT/${name}_mode.json" >/dev/null
done
