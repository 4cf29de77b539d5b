# Reverse Poiseuille flow with the resolution interface across the flow: fine particles
# (dx = 0.0125) in the middle third of x, coarse ones (0.025) elsewhere. The flow carries
# particles through both interfaces, so coarse particles split where they enter the fine
# band and fine ones merge in fours where they leave it, thousands of times over the run.
name: rpf2d_cross
box: [1.0, 2.0]
periodic: [true, true]
dx: 0.0125
fluid:
  density: 1.0
  viscosity: 0.1
  sound_speed: 10.0
  gamma: 1.0
  background_pressure: 5.0
body_force:
  kind: reverse_poiseuille
  magnitude: 1.0
# `--set transport_velocity.time_scale=0.5` keeps the particles ordered where they split
# and merge, at about 30% more work per step (README, dual resolution: the tradeoff
# command runs both).
multi_resolution:
  fine_region:
    - kind: band
      axis: 0
      lo: 0.3333333333333333
      hi: 0.6666666666666666
  every: 1
  hysteresis: 1.0
t_end: 5.0
output:
  every: 200
  connectivity_radius: 0.036
