# GNS-5-64 on the TGV 2D family: gns_tgv2d_speed_scaled.yaml (each graph read in units of its
# own speed, noise following the speed) with its schedule stretched from 9,000 to 15,000
# steps as gns_tgv2d_15k.yaml stretches the shipped recipe (the unrolls start at 4%, 60% and
# 80% of the run; the rate decays by 0.1 per half run).
#   family configs/families/tgv2d_small.yaml --out data/tgv2d_small
#   train configs/train/gns_tgv2d_speed_scaled_15k.yaml --out runs/gns_tgv2d_speed_scaled_15k
data:
  source: {format: mrflow, path: data/tgv2d_small}
  input_frames: 6
  batch_size: 1
  noise_std: 3.0e-4
  noise_follows_speed: true
  scale_by_speed: true
  pushforward: {steps: [0, 600, 9000, 12000], unrolls: [0, 1, 2, 3], probs: [18, 2, 1, 1]}
model:
  latent: 64
  hidden_layers: 2
  processor: {kind: independent, layers: 5}
  decoder: {kind: mean}
optimizer:
  lr: 5.0e-4
  lr_final: 1.0e-6
  decay_rate: 0.1
  decay_steps: 7500
  warmup_steps: 200
schedule:
  steps: 15000
  checkpoint_every: 500
  log_every: 50
  validate_every: 1000
  validation_steps: 20
  validation_windows: 8
seed: 0
