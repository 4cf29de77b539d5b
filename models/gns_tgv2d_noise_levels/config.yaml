data:
  source:
    format: mrflow
    path: data/tgv2d_small
    split:
    - 0.5
    - 0.25
  input_frames: 6
  input_accelerations: 0
  batch_size: 1
  noise_std: 0.00025
  noise_follows_speed: true
  noise_levels:
  - 0.0
  - 1.732
  scale_by_speed: true
  pushforward:
    steps:
    - 0
    - 600
    - 9000
    - 12000
    unrolls:
    - 0
    - 1
    - 2
    - 3
    probs:
    - 18.0
    - 2.0
    - 1.0
    - 1.0
  edge_headroom: 1.2
  prefetch: 4
model:
  latent: 64
  hidden_layers: 2
  processor:
    kind: independent
    layers: 5
  decoder:
    kind: mean
optimizer:
  lr: 0.0005
  lr_final: 1e-6
  decay_rate: 0.1
  decay_steps: 7500
  grad_clip_norm: null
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
