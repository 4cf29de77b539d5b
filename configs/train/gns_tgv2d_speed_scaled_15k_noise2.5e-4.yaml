# GNS-5-64 on the TGV 2D family: gns_tgv2d_speed_scaled_15k.yaml (each graph read in units of
# its own speed, noise following the speed, 15,000 steps) with the noise at 2.5e-4 instead of
# 3e-4, the level at which the two 15k runs' end energies (noise 3e-4: 0.947 of the truth's,
# the vortex damped; 1.5e-4: 1.11, the jitter grown) interpolate to the truth's. The best
# TGV 2D recipe (issue 11, stop 28): the README's accuracy section, docs/experiments.md.
#   family configs/families/tgv2d_small.yaml --out data/tgv2d_small
#   train configs/train/gns_tgv2d_speed_scaled_15k_noise2.5e-4.yaml --out runs/gns_tgv2d_speed_scaled_15k_noise2.5e-4
# (the committed results were trained with `train configs/train/gns_tgv2d_speed_scaled_15k.yaml
# --set data.noise_std=2.5e-4`, the same configuration.)
data:
  source: {format: mrflow, path: data/tgv2d_small}
  input_frames: 6
  batch_size: 1
  noise_std: 2.5e-4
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
