# cylinder2d_turek.yaml at dual resolution: fine particles (dx = 0.01025, D = 9.8 spacings)
# in a box round the disc and its near wake, x in [0, 1.0] (2 D ahead of the disc's centre
# to 8 D behind it) and y in [0.05, 0.36] (1.5 D below the axis to 1.6 D above it), and in
# the damping zone's last stretch, x in [2.5, 2.706] with the same y, where the coarse
# inflow splits before it re-enters at x = 0 (the zone relaxes the splits' disorder); coarse
# particles (2 dx = 0.0205) elsewhere: 0.34 of the channel's area is fine. The wake merges as
# it leaves the box at x = 1.0. The walls' particles are fine. The density is the hybrid
# one: eq. (10) wherever a particle's support is of one size, the continuity equation (reset
# by eq. 11) near the interface and at coarse particles by the walls (docs/equations.md).
# `tradeoff --case wake` compares it with fine-only and coarse-only runs of
# cylinder2d_turek.yaml.
name: cylinder2d_turek_dual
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
multi_resolution:
  density: hybrid
  fine_region:
    - {kind: box, lo: [0.0, 0.05], hi: [1.0, 0.36]}
    - {kind: box, lo: [2.5, 0.05], hi: [2.706, 0.36]}
  every: 1
  hysteresis: 1.0
position_noise: 0.1
t_end: 8.0
dt: 0.000125
output:
  every: 400
