# LagrangeBench's Taylor-Green 2D dataset recipe (its data_gen/lagrangebench_data/
# dataset_tgv.sh, JAX-SPH v0.0.2): 2,500 particles at dx 0.02 in the unit periodic box,
# Re 100, each trajectory from its own relaxed random particle set (the lattice displaced
# by Gaussian noise of 0.25 dx, relaxed with the transport velocity at rest), then the
# vortex from t = 0 to 5 at dt 4e-4, every 100th step written (126 frames); seeds 0..199,
# split 100/50/50 by trajectory.
#   family configs/families/tgv2d.yaml --out data/tgv2d
# Difference from the recipe: the flow keeps the transport velocity (JAX-SPH's flow runs
# without, tvf = 0). Without it the kinetic energy is 31% below the analytic decay at t = 1
# and 56% at t = 2; with it 1.5% and 3.2% above (README, "Dataset families").
scene: ../scenes/tgv2d.yaml
set:
  - "start={kind: relaxed, steps: 5000, noise: 0.25}"
  - position_noise=0
trajectories: {train: 100, valid: 50, test: 50}
seed: 0
