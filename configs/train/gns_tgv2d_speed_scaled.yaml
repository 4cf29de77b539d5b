# GNS-5-64 on the TGV 2D family: gns_tgv2d_speed_noise.yaml (noise following each window's
# speed) with each graph read in units of its own speed (data.scale_by_speed): the velocity
# history divided by s, the RMS speed of the last input frame over the training mean, ln s
# one more node feature, the predicted acceleration multiplied by s. A decaying vortex is
# then nearly stationary in the network's units, and its one-step errors shrink with the
# flow instead of staying at an absolute floor, which every unscaled model's end-of-rollout
# jitter showed (issue 11, point 5; docs/experiments.md).
#   family configs/families/tgv2d_small.yaml --out data/tgv2d_small
#   train configs/train/gns_tgv2d_speed_scaled.yaml --out runs/gns_tgv2d_speed_scaled
data:
  source: {format: mrflow, path: data/tgv2d_small}
  input_frames: 6
  batch_size: 1
  noise_std: 3.0e-4
  noise_follows_speed: true
  scale_by_speed: true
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
  warmup_steps: 200
schedule:
  steps: 9000
  checkpoint_every: 500
  log_every: 50
  validate_every: 1000
  validation_steps: 20
  validation_windows: 8
seed: 0
