# The RPF transient family of rpf2d_transient.yaml (from rest, t = 0 to 5, the force
# magnitude g drawn per trajectory from [0.5, 1.5]) at the size one working session can
# generate and train on: 24 trajectories, split 16/2/6 by trajectory, the same seed as
# the full family (so its first members draw the same g values in the same order).
# results/family_rpf2d_transient_small.json has the measured generation time.
#   family configs/families/rpf2d_transient_small.yaml --out data/rpf2d_transient_small --jobs 2
scene: ../scenes/rpf2d.yaml
set: [t_end=5.0]
trajectories: {train: 16, valid: 2, test: 6}
seed: 1000
vary:
  - {key: body_force.magnitude, range: [0.5, 1.5]}
