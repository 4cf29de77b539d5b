# The TGV 2D family of tgv2d.yaml (LagrangeBench's dataset_tgv.sh recipe: 2,500 particles,
# dx 0.02, Re 100, relaxed random start, dt 4e-4, t_end 5, 126 frames) at the size one
# working session can generate and train on: 18 trajectories, split 10/2/6 by trajectory
# (seeds 0..9 train, 10..11 valid, 12..17 test), about 50 minutes on 2 cores at the
# 172 s per member of 2026-12-16 (results/family_tgv2d_small.json), the full family 9.5 hours.
#   family configs/families/tgv2d_small.yaml --out data/tgv2d_small
# The learned results in the README (results/learning/tgv2d_test.json) were trained and
# measured on it: all 24 windows of its 6 test trajectories, LagrangeBench's 50 being out
# of reach of a session that must also generate them.
scene: ../scenes/tgv2d.yaml
set:
  - "start={kind: relaxed, steps: 5000, noise: 0.25}"
  - position_noise=0
trajectories: {train: 10, valid: 2, test: 6}
seed: 0
