# cylinder2d.yaml at dual resolution with the fine particles (dx = 0.02) in a band along the
# whole channel, y in [0.12, 0.68] (1.4 D either side of the axis), coarse ones (0.04) in
# the two layers of 0.12 at the walls: 0.70 of the channel's area is fine. The wake stays
# fine all the way round the periodic channel, so it comes back to the disc as it does in
# the fine-only run; with the fine region a box round the disc and its near wake
# (cylinder2d_dual.yaml) the coarse region filters the wake before it comes back, and the
# disc sees another inflow. `tradeoff --case wake` compares both with fine-only and
# coarse-only runs of cylinder2d.yaml.
name: cylinder2d_dual_band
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
    - {kind: band, axis: 1, lo: 0.12, hi: 0.68}
  every: 1
  hysteresis: 1.0
position_noise: 0.1
t_end: 12.0
dt: 0.00025
output:
  every: 200
