# Taylor-Green vortex, 2D, Re = 100 (docs/validation.md): unit periodic box,
# u = -cos(2 pi x) sin(2 pi y), v = sin(2 pi x) cos(2 pi y), eta = 0.01, dx = 0.02
# (2500 particles), dt = 4e-4, c0 = 10 (Mach 0.1), no background pressure in the EOS
# (as JAX-SPH: in standard SPH it couples to particle disorder and makes the energy
# oscillate). Kinetic energy decays as 0.25 exp(-16 pi^2 nu t).
#
# The vortex's hyperbolic points stretch a Lagrangian particle lattice by exp(2 pi t):
# with particles moving at the fluid velocity, they line up in rows by t ~ 0.1 and the
# summation density, and with it the pressure, goes wrong at every resolution. The
# transport velocity (Adami et al. 2013) keeps the distribution isotropic, but only once
# the lattice's symmetry is broken: a perfect lattice deforms affinely and the shift,
# a density gradient, stays zero. Hence the jittered start (0.2 dx).
name: tgv2d
box: [1.0, 1.0]
periodic: [true, true]
dx: 0.02
fluid:
  density: 1.0
  viscosity: 0.01
  sound_speed: 10.0
  gamma: 1.0
  background_pressure: 0.0
initial_velocity:
  kind: taylor_green
  amplitude: 1.0
transport_velocity:
  time_scale: 0.5
position_noise: 0.2
seed: 1
t_end: 5.0
dt: 0.0004
output:
  every: 100
