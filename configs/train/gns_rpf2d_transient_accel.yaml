# GNS-5-64 on the RPF transient family (configs/families/rpf2d_transient_small.yaml: from
# rest to t = 5, the force magnitude g drawn per trajectory from [0.5, 1.5] and given to the
# network as the external-force feature), at the budget of one working session on this
# 2-core CPU:
#   family configs/families/rpf2d_transient_small.yaml --out data/rpf2d_transient_small --jobs 2
#   train configs/train/gns_rpf2d_transient_accel.yaml --out runs/gns_rpf2d_transient_accel
# The recipe of gns_tgv2d.yaml (LagrangeBench's defaults: 6 input frames, batch 1, Adam
# from 5e-4 decaying by 0.1 per half run, the pushforward unrolls 0/1/2/3 with weights 18/2/1/1 starting at 4%, 60% and 80% of the run) without its
# learning-rate warm-up, which the ablations did not support (results/learning/ablations.json:
# the run without it was better in both MSE20 and the long rollout), and with the random-walk
# noise at 3e-5 instead of LagrangeBench's 3e-4: this flow's acceleration is the viscous
# term nu u_yy, which the network reads from the velocity differences of neighbouring rows,
# about 3e-4 per frame at g = 1 (u_yy dx^2 dt_frame with u_yy ~ g/nu = 10, dx = 0.025,
# dt_frame = 0.05), as small as the noise of 3e-4 itself; trained with it, the model
# was no better than constant velocity (results/learning/rpf2d_transient_noise3e-4_test.json).
# The same with the latest 4 accelerations of the input history as node features
# (data.input_accelerations): the first run showed the spin-up over-accelerated, and the
# constant-acceleration extrapolation 6x better than the model; with the accelerations the
# network sees the per-frame change at order one instead of under a tenth of its input.
# 4,500 steps of the run without them took 28-30 minutes of this machine on 2026-12-16
# (results/learning/train_gns_rpf2d_transient.json has the measured budget).
data:
  source: {format: mrflow, path: data/rpf2d_transient_small}
  input_frames: 6
  batch_size: 1
  noise_std: 3.0e-5
  input_accelerations: 4
  pushforward: {steps: [0, 180, 2700, 3600], unrolls: [0, 1, 2, 3], probs: [18, 2, 1, 1]}
model:
  latent: 64
  hidden_layers: 2
  processor: {kind: independent, layers: 5}
  decoder: {kind: mean}
optimizer:
  lr: 5.0e-4
  lr_final: 1.0e-6
  decay_rate: 0.1
  decay_steps: 2250
schedule:
  steps: 4500
  checkpoint_every: 500
  log_every: 50
  validate_every: 1000
  validation_steps: 20
  validation_windows: 6
seed: 0
