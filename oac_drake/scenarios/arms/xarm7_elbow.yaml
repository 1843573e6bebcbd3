# UFactory xArm7, 7-DOF: the same move past a sphere beside the elbow, outside its SOI at the start: without avoidance link 3 passes 72 mm into the
# sphere of influence (placed from the qp free run's path); the elbow's self-motion avoids it.
name: xarm7_elbow
description: 'UFactory xArm7, 7-DOF: the same move past a sphere beside the elbow,
  outside its SOI at the start'
arm_model: xarm7
initial_positions: [0.0, -0.4, 0.0, 1.1, 0.0, 1.5, 0.0]
start_delay: 0.5
waypoints:
- [0.357, 0.2, 0.513]
durations: [3.0]
duration: 4.0
torque_saturation: true
obstacles:
- center: [0.189, 0.217, 0.691]
  radius: 0.05
  soi_radius: 0.2
