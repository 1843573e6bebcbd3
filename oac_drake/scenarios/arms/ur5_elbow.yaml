# Universal Robots UR5, 6-DOF: the same move past a sphere beside the wrist, outside its SOI
# at the start and at the end: without avoidance link 4's capsule passes 36 mm into the
# sphere of influence mid-move (placed from the none run's path); a 6-DOF arm with a
# position task has no elbow self-motion to spare, so the wrist's self-motion avoids it.
name: ur5_elbow
description: 'Universal Robots UR5, 6-DOF: the same move past a sphere beside the
  wrist, outside its SOI at the start and at the end'
arm_model: ur5
initial_positions: [0.0, -1.8, 1.8, -1.57, -1.57, 0.0]
start_delay: 0.5
waypoints:
- [0.39, 0.309, 0.421]
durations: [3.0]
duration: 4.0
torque_saturation: true
obstacles:
- center: [0.497, 0.216, 0.483]
  radius: 0.05
  soi_radius: 0.09
