# Schaefer & Turek's (1996) benchmark 2D-2 in a periodic box: a disc of diameter D = 0.1
# centred at (0.2, 0.2) in a channel 0.41 high between no-slip walls (blockage 0.24, the
# disc 0.005 below the centre line), a parabolic inflow of mean U = 1 (peak 1.5) at x = 0,
# nu = 0.001 (Re = U D / nu = 100). The benchmark's outflow at x = 2.2 is a damping zone
# here, x in [2.2, 2.706]: the fluid crossing it relaxes to the inflow parabola (rate rising
# to 400 / time unit), so what re-enters at x = 0 is the benchmark's inflow and not the wake
# (mrflow_sph::damping). The zone drives the flow, its target ramped from rest over t = 1.
# rho0 = 1, c0 = 15 (Mach 0.1 at the peak inflow), Tait gamma = 1, the transport velocity,
# dx = 0.41 / 40 = 0.01025 (D = 9.8 spacings; 10,560 fluid particles), a lattice jittered by
# 0.1 dx. `tradeoff --case wake` (with this scene) measures C_D, C_L and St against the
# benchmark's bounds (mrflow_sph::reference::SCHAEFER_TUREK_2D2) at dx and at 2 dx, and the
# dual-resolution variant cylinder2d_turek_dual.yaml against both.
name: cylinder2d_turek
box: [2.706, 0.41]
periodic: [true, false]
dx: 0.01025
fluid:
  density: 1.0
  viscosity: 0.001
  sound_speed: 15.0
  gamma: 1.0
  background_pressure: 0.0
transport_velocity:
  time_scale: 0.5
walls:
  - {kind: side, axis: 1, side: low}
  - {kind: side, axis: 1, side: high}
  - {kind: disc, centre: [0.2, 0.2], radius: 0.05}
damping:
  axis: 0
  span: [2.2, 2.706]
  rate: 400.0
  target: {kind: parabolic, mean_velocity: 1.0, across: 1}
  ramp: 1.0
position_noise: 0.1
t_end: 8.0
dt: 0.000125
output:
  every: 400
