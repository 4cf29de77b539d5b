# GNS-5-64 on the TGV 2D family: gns_tgv2d_speed_scaled_15k_noise2.5e-4.yaml with a noise
# level drawn per window, uniformly between 0 and sqrt(3) times the noise (the same mean
# noise variance). With one level the network never sees inputs as clean as a good
# rollout's, and how much it smooths them is not pinned by the data: that smoothing damps
# the vortex by a different amount from run to run (issue 11, stops 27-30). With levels from
# 0 it learns how much noise an input holds from the input itself (docs/experiments.md,
# stop 37).
#   family configs/families/tgv2d_small.yaml --out data/tgv2d_small
#   train configs/train/gns_tgv2d_noise_levels.yaml --out runs/gns_tgv2d_noise_levels
data:
  source: {format: mrflow, path: data/tgv2d_small}
  input_frames: 6
  batch_size: 1
  noise_std: 2.5e-4
  noise_levels: [0.0, 1.732]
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
  validation_full_length: true
seed: 0
