# Universal Robots UR5, 6-DOF: the same move past a sphere beside the elbow, outside its SOI at the start: without avoidance link 2 passes 62 mm into the
# sphere of influence (placed from the qp free run's path); the elbow's self-motion avoids it.
name: ur5_elbow
description: 'Universal Robots UR5, 6-DOF: the same move past a sphere beside the
  elbow, outside its SOI at the start'
arm_model: ur5
initial_positions: [0.0, -1.8, 1.8, -1.57, -1.57, 0.0]
start_delay: 0.5
waypoints:
- [0.39, 0.309, 0.421]
durations: [3.0]
duration: 4.0
torque_saturation: true
obstacles:
- center: [0.122, 0.226, 0.503]
  radius: 0.05
  soi_radius: 0.2
