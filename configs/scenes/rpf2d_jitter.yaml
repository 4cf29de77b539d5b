# The reverse Poiseuille flow of rpf2d.yaml started from a lattice jittered by up to 0.3 dx:
# the disorder experiment of docs/experiments.md (validate --rpf configs/scenes/rpf2d_jitter.yaml).
name: rpf2d_jitter
box: [1.0, 2.0]
periodic: [true, true]
dx: 0.025
fluid:
  density: 1.0
  viscosity: 0.1
  sound_speed: 10.0
  gamma: 1.0
  background_pressure: 5.0
body_force:
  kind: reverse_poiseuille
  magnitude: 1.0
t_end: 5.0
dt: 0.0005
output:
  every: 100
  connectivity_radius: 0.036
position_noise: 0.3
seed: 0
