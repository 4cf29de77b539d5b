# GNS-5-64 on the TGV 2D family with the three changes to gns_tgv2d.yaml (LagrangeBench's
# recipe compressed to 9,000 steps) that the low-resolution ablations supported, each
# measured alone (results/learning/ablations.json, TGV 2D at dx 0.04, 3,000 steps):
#   - no learning-rate warm-up: MSE20 3.0e-4 against 4.5e-4 with it, and the long
#     rollouts' end energy 117x the truth's against 165x;
#   - random-walk noise 1e-3 instead of 3e-4: MSE20 3.1e-4, end energy 13x against 165x
#     (it damps the flow early, which this full-resolution run measures);
#   - gradient clipping at a global norm of 1: MSE20 unchanged (4.3e-4), end energy 42x.
#   family configs/families/tgv2d_small.yaml --out data/tgv2d_small
#   train configs/train/gns_tgv2d_tuned.yaml --out runs/gns_tgv2d_tuned
# The combination was not ablated at low resolution before this run (scripts/ablations.sh
# combined has it). 9,000 steps of gns_tgv2d.yaml took 54 minutes of this machine.
data:
  source: {format: mrflow, path: data/tgv2d_small}
  input_frames: 6
  batch_size: 1
  noise_std: 1.0e-3
  pushforward: {steps: [0, 360, 5400, 7200], unrolls: [0, 1, 2, 3], probs: [18, 2, 1, 1]}
model:
  latent: 64
  hidden_layers: 2
  processor: {kind: independent, layers: 5}
  decoder: {kind: mean}
optimizer:
  lr: 5.0e-4
  lr_final: 1.0e-6
  decay_rate: 0.1
  decay_steps: 4500
  grad_clip_norm: 1.0
schedule:
  steps: 9000
  checkpoint_every: 500
  log_every: 50
  validate_every: 1000
  validation_steps: 20
  validation_windows: 8
seed: 0
