# Plane Poiseuille flow between two no-slip walls, 2D: the lower half of rpf2d.yaml with
# walls in place of its symmetry lines (Adami, Hu & Adams 2012 walls, three layers of wall
# particles behind each): periodic in x, walls at y = 0 and y = 1, f_x = +1, the RPF fluid
# (rho0 = 1, eta = 0.1, c0 = 10, background pressure 5), dx = 0.025 (40 x 40 = 1600 fluid
# particles), from rest to t = 5. The profile is mrflow_sph::analytic::channel_poiseuille_ux,
# steady peak g H^2/(8 nu) = 1.25; the tests run the same flow at dx = 0.05 (2D) and 0.1 (3D).
name: channel2d
box: [1.0, 1.0]
periodic: [true, false]
dx: 0.025
fluid:
  density: 1.0
  viscosity: 0.1
  sound_speed: 10.0
  gamma: 1.0
  background_pressure: 5.0
body_force:
  kind: constant
  acceleration: [1.0, 0.0]
walls:
  - {kind: side, axis: 1, side: low}
  - {kind: side, axis: 1, side: high}
t_end: 5.0
dt: 0.0005
output:
  every: 100
  connectivity_radius: 0.036
