# The first 12 of the full TGV 2D family's 50 test trajectories (configs/families/tgv2d.yaml
# members 150..161, seeds 150..161), for a session that cannot also generate all 50 of
# tgv2d_test50.yaml (52 members at 95 s each with 2 jobs here on Dec 21: 82 min); tgv2d_test50_part2.yaml holds the other 38
# (members 162..199). A member is its seed's trajectory whatever the family, so the two parts'
# test splits together are tgv2d_test50.yaml's. The format's training and validation
# trajectories are members 148 and 149 here, as in tgv2d_test50.yaml, not used.
#   family configs/families/tgv2d_test50_part1.yaml --out data/tgv2d_test50_part1
scene: ../scenes/tgv2d.yaml
set:
  - "start={kind: relaxed, steps: 5000, noise: 0.25}"
  - position_noise=0
trajectories: {train: 1, valid: 1, test: 12}
seed: 148
