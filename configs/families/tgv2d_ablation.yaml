# The TGV 2D recipe of tgv2d_small.yaml at half the resolution (dx 0.04, 625 particles;
# everything else as LagrangeBench's dataset_tgv.sh: Re 100, relaxed random start, dt 4e-4,
# t_end 5, 126 frames), the platform of the training recipe's ablations (issue 11,
# point 3; docs/experiments.md): about a quarter of the particles, so a quarter of the
# generation and training time per step, and several training runs fit one session.
# 16 trajectories split 10/2/4 (seeds 100..115, disjoint from tgv2d_small's 0..17).
#   family configs/families/tgv2d_ablation.yaml --out data/tgv2d_ablation
scene: ../scenes/tgv2d.yaml
set:
  - dx=0.04
  - "start={kind: relaxed, steps: 5000, noise: 0.25}"
  - position_noise=0
trajectories: {train: 10, valid: 2, test: 4}
seed: 100
