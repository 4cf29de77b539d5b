# Dual-resolution reverse Poiseuille flow as in the RPF run of Bohaju et al. 2023: fine
# particles (dx = 0.0125) in the lower half (0 <= y <= 1), coarse ones (2 dx = 0.025) in
# the upper half, so
# 6400 fine + 1600 coarse = 8000 particles. The resolution bands run parallel to the flow:
# no particle crosses the interface, so no split or merge is expected. Same fluid and
# force as rpf2d.yaml; the time step comes from the fine particles (eq. 17).
name: rpf2d_mr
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
      axis: 1
      lo: 0.0
      hi: 1.0
t_end: 5.0
output:
  every: 200
  connectivity_radius: 0.036
