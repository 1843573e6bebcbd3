# elbow_sphere with the full pose as the task (m = 6): the tool turns 0.2 rad
# about the vertical while it moves, so only one redundant row is left (the
# upper-arm rotation, joint 3), and the obstacle beside the elbow must take it.
name: pose_elbow
description: a position and orientation move (m = 6, r = 1) past an obstacle beside the elbow
initial_positions: [0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0]
start_delay: 0.5
waypoints:
  - [0.55, 0.3, 0.5]
orientations:
  - [-0.28962, 2.88651, 0.03516]
durations: [3.0]
duration: 4.0
obstacles:
  - center: [0.3, 0.2, 0.75]
    radius: 0.05
    soi_radius: 0.17
