# UFactory xArm7, 7-DOF: the same move past a sphere beside the forearm, outside its SOI
# at the start and at the end: without avoidance link 4's capsule passes 34 mm into the
# sphere of influence (placed from the none run's path); the elbow's self-motion avoids it.
name: xarm7_elbow
description: 'UFactory xArm7, 7-DOF: the same move past a sphere beside the
  forearm, outside its SOI at the start and at the end'
arm_model: xarm7
initial_positions: [0.0, -0.4, 0.0, 1.1, 0.0, 1.5, 0.0]
start_delay: 0.5
waypoints:
- [0.357, 0.2, 0.513]
durations: [3.0]
duration: 4.0
torque_saturation: true
obstacles:
- center: [0.198, 0.183, 0.708]
  radius: 0.05
  soi_radius: 0.09
