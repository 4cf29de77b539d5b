# cylinder2d.yaml on the dual-resolution solver with everything fine (dx = 0.02): the same
# particles as the fine-only run, the dual solver's density (the continuity equation,
# reset by eq. 11; the single-resolution solver sums it). `tradeoff --case wake` runs it as
# the second reference, which separates what the resolution changes from what the density
# formulation does.
name: cylinder2d_dual_allfine
box: [2.4, 0.8]
periodic: [true, false]
dx: 0.02
fluid:
  density: 1.0
  viscosity: 0.002
  sound_speed: 15.0
  gamma: 1.0
  background_pressure: 0.0
body_force: {kind: constant, acceleration: [0.0, 0.0]}
flow_control: {axis: 0, mean_velocity: 1.0, time_scale: 0.1}
transport_velocity:
  time_scale: 0.5
walls:
  - {kind: side, axis: 1, side: low}
  - {kind: side, axis: 1, side: high}
  - {kind: disc, centre: [0.6, 0.4], radius: 0.1}
multi_resolution:
  fine_region:
    - {kind: band, axis: 1, lo: 0.0, hi: 0.8}
  every: 1
  hysteresis: 1.0
position_noise: 0.1
t_end: 12.0
dt: 0.00025
output:
  every: 200
