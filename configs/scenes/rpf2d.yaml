# Reverse Poiseuille flow, 2D, with the public JAX-SPH / LagrangeBench parameters
# (docs/validation.md): periodic 1 x 2 box, f_x = +1 below y = 1 and -1 above,
# dx = 0.025 (40 x 80 = 3200 particles), rho0 = 1, eta = 0.1, c0 = 10, gamma = 1,
# p0 = 100, background pressure 0.05 p0 = 5, dt = 5e-4, frames every 100 steps.
name: rpf2d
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
