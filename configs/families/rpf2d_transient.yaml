# Reverse Poiseuille flow 2D from rest, the transient (the second family of the learning
# issue): our rpf2d scene (JAX-SPH / LagrangeBench parameters, 3,200 particles, dx 0.025,
# eta 0.1, c0 10, dt 5e-4, a frame every 100 steps) from t = 0 to 5, each trajectory with
# its own force magnitude g drawn uniformly from [0.5, 1.5] (LagrangeBench's RPF: g = 1).
# The slowest mode of each band spins up with time constant 1/(pi^2 nu) = 1.0, so t = 5
# covers the whole transient; the steady peak speed g/(8 nu) reaches 1.9, Mach 0.19 at
# g = 1.5. Each trajectory carries its g (the family's metadata and, in the
# LagrangeBench layout, the group attribute g_ext_magnitude; LagrangeBench's own reader
# uses force.py, the first member's g, for all).
#   family configs/families/rpf2d_transient.yaml --out data/rpf2d_transient
scene: ../scenes/rpf2d.yaml
set: [t_end=5.0]
trajectories: {train: 100, valid: 50, test: 50}
seed: 1000
vary:
  - {key: body_force.magnitude, range: [0.5, 1.5]}
