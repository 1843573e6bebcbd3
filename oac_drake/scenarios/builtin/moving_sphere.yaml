# An obstacle crossing over the elbow at 0.25 m/s while the end effector moves.
name: moving_sphere
description: an obstacle sweeping toward and past the elbow at 0.25 m/s
initial_positions: [0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0]
start_delay: 0.5
waypoints:
  - [0.55, 0.3, 0.5]
durations: [3.0]
duration: 5.0
obstacles:
  - center: [0.24, 0.6, 0.85]
    velocity: [0.0, -0.25, 0.0]
    radius: 0.05
    soi_radius: 0.17
