# GNS-10-128 on reverse Poiseuille flow 2D, with the LagrangeBench recipe (docs/equations.md,
# the learned simulator): 6 input frames (5 velocities), random-walk noise 3e-4, batch 1, Adam with
# lr 5e-4 decaying by 0.1 per decay_steps towards 1e-6; LagrangeBench decays per 1e5 of its
# 500k steps, this budget of 1,800 steps per 1,000 (lr 8e-6 at the end), so that the
# learning rate falls within the hour instead of staying at 5e-4. The dataset is our solver's
# rpf2d scene run to t = 200 (frames every 0.05), split 2:1:1 in time:
#   sph configs/scenes/rpf2d.yaml --out data/rpf2d_lb --set t_end=200 --flush-every 900
# LagrangeBench trains 500k steps on a GPU; this budget fits about an hour of this 2-core CPU.
data:
  source: {format: mrflow, path: data/rpf2d_lb, split: [0.5, 0.25]}
  input_frames: 6
  batch_size: 1
  noise_std: 3.0e-4
model:
  latent: 128
  hidden_layers: 2
  processor: {kind: independent, layers: 10}
  decoder: {kind: mean}
optimizer:
  lr: 5.0e-4
  lr_final: 1.0e-6
  decay_rate: 0.1
  decay_steps: 1000
schedule:
  steps: 1800
  checkpoint_every: 100
  log_every: 25
  validate_every: 300
  validation_steps: 20
seed: 0
