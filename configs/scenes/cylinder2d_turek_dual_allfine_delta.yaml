# On the continuity density, which the dual scenes it varies had until stop 35 (now hybrid).
# cylinder2d_turek_dual_allfine.yaml with the density diffusion term of Molteni & Colagrossi
# (delta = 0.1) in the continuity equation: multi_resolution.density_diffusion (an experiment of
# issue 12, docs/experiments.md).
name: cylinder2d_turek_dual_allfine_delta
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
  fine_region:
    - {kind: band, axis: 1, lo: 0.0, hi: 0.41}
  every: 1
  hysteresis: 1.0
  density_diffusion: 0.1
position_noise: 0.1
t_end: 8.0
dt: 0.000125
output:
  every: 400
