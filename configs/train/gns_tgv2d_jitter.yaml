# GNS-5-64 on the TGV 2D family: gns_tgv2d.yaml (LagrangeBench's recipe compressed to 9,000
# steps) with static position jitter on the inputs and a target that undoes 30% of the
# last frame's position noise (data.noise_position_jitter, data.noise_position_correction).
# The low-resolution ablations (results/learning/ablations.json, TGV 2D at dx 0.04, 3,000
# steps) with jitter 0.05 dx and correction 0.3, two seeds: energy at step 115 22x and 15x
# the truth's and particle jitter 316x and 243x, against the base recipe's 37-165x and
# 518-2,452x over three seeds, MSE20 2.5-3.4e-4 against 3.2-4.5e-4, the vortex slightly
# more damped. 0.05 dx here is 1e-3.
#   family configs/families/tgv2d_small.yaml --out data/tgv2d_small
#   train configs/train/gns_tgv2d_jitter.yaml --out runs/gns_tgv2d_jitter
data:
  source: {format: mrflow, path: data/tgv2d_small}
  input_frames: 6
  batch_size: 1
  noise_std: 3.0e-4
  noise_position_jitter: 1.0e-3
  noise_position_correction: 0.3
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
