# The last 38 of the full TGV 2D family's 50 test trajectories (members 162..199, seeds
# 162..199); see tgv2d_test50_part1.yaml. The format's training and validation trajectories
# are members 160 and 161 here (part 1's last two test trajectories), not used.
#   family configs/families/tgv2d_test50_part2.yaml --out data/tgv2d_test50_part2
scene: ../scenes/tgv2d.yaml
set:
  - "start={kind: relaxed, steps: 5000, noise: 0.25}"
  - position_noise=0
trajectories: {train: 1, valid: 1, test: 38}
seed: 160
