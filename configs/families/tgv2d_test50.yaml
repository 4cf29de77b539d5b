# The test split of the full TGV 2D family (configs/families/tgv2d.yaml: members 150..199,
# seeds 150..199, the 50 trajectories LagrangeBench's recipe tests on), for measuring the
# models trained on tgv2d_small.yaml on the full test split. The family format needs a
# training and a validation trajectory: they are the full family's members 148 and 149,
# not used here.
#   family configs/families/tgv2d_test50.yaml --out data/tgv2d_test50
scene: ../scenes/tgv2d.yaml
set:
  - "start={kind: relaxed, steps: 5000, noise: 0.25}"
  - position_noise=0
trajectories: {train: 1, valid: 1, test: 50}
seed: 148
