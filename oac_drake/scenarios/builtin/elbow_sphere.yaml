# One static sphere beside the path of the elbow. Without avoidance the upper
# arm passes ~0.1 m deep into the sphere of influence and hits the obstacle;
# the redundancy (the elbow's self-motion) is what avoids it.
name: elbow_sphere
description: one static obstacle in the path of the elbow during a lateral end-effector move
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
