# GNS-5-64 on the TGV 2D family (configs/families/tgv2d_small.yaml; LagrangeBench's recipe
# and GNS-5-64 model), at the budget of one working session on this 2-core CPU:
#   family configs/families/tgv2d_small.yaml --out data/tgv2d_small
#   train configs/train/gns_tgv2d.yaml --out runs/gns_tgv2d
# LagrangeBench's settings (its defaults.yaml at v0.2: 6 input frames, random-walk noise
# 3e-4, batch 1, Adam from 5e-4 decaying by 0.1 towards 1e-6, the pushforward unrolls
# 0/1/2/3 with weights 18/2/1/1) with its 500k-step schedule compressed to this run's
# 9,000 steps (the unrolls start at the same fractions of the run, 4%, 60% and 80%; the
# decay by 0.1 per half run instead of per fifth, so the rate ends at 5e-6, not 1e-6), and
# a 200-step warm-up of the rate (Adam's first updates, from a second-moment estimate of a
# handful of batches, are a run's largest). 9,000 steps is what about 55 minutes of this
# machine allow (results/learning/train_gns_tgv2d.json has the measured budget).
data:
  source: {format: mrflow, path: data/tgv2d_small}
  input_frames: 6
  batch_size: 1
  noise_std: 3.0e-4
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
