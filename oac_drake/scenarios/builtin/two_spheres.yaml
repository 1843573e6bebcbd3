# Claim 1 of the patent: the critical point nearest the first sphere is held,
# and while it is held a second sphere becomes active and is held as well.
name: two_spheres
description: a first obstacle is held while the avoidance motion brings a second one into play
initial_positions: [0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0]
start_delay: 0.5
waypoints:
  - [0.55, 0.3, 0.5]
durations: [3.0]
duration: 4.0
obstacles:
  - center: [0.3, 0.2, 0.75]
    radius: 0.05
    soi_radius: 0.17
  - center: [0.22, -0.16, 0.78]
    radius: 0.05
    soi_radius: 0.17
