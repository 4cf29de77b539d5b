# cylinder2d_turek.yaml on the dual-resolution solver with everything fine (dx = 0.01025):
# the same particles as the fine-only run and the dual solver's density, the hybrid one
# (eq. 10 wherever a particle's support is of one size, which all fine is everywhere: this
# run is the dual solver on eq. 10, tests/sph_dual.rs). `tradeoff --case wake` runs it as
# the second reference, which separates what the resolution changes from what the rest of
# the dual solver (its pair weight, the passes' machinery) does.
name: cylinder2d_turek_dual_allfine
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
    - {kind: band, axis: 1, lo: 0.0, hi: 0.41}
  every: 1
  hysteresis: 1.0
position_noise: 0.1
t_end: 8.0
dt: 0.000125
output:
  every: 400
