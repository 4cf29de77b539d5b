# cylinder2d.yaml at dual resolution: fine particles (dx = 0.02, D = 10 spacings) in a box
# around the disc and its near wake, x in [0.3, 1.6] (1.5 D ahead of the disc's centre to
# 5 D behind it) and y in [0.12, 0.68] (1.4 D either side of the axis), coarse ones
# (0.04) elsewhere: 0.38 of the channel's area is fine. Wake particles merge as they leave
# the box downstream and split as the periodic channel brings them back upstream of the
# disc. The walls' particles are fine, five layers deep (a coarse particle meets them with
# h_ij = 1.5 h). `tradeoff --case wake` compares it with fine-only and coarse-only runs of
# cylinder2d.yaml.
name: cylinder2d_dual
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
    - {kind: box, lo: [0.3, 0.12], hi: [1.6, 0.68]}
  every: 1
  hysteresis: 1.0
position_noise: 0.1
t_end: 12.0
dt: 0.00025
output:
  every: 200
