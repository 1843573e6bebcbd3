# Franka Emika Panda, 7-DOF: the same move past a sphere beside the elbow, outside its SOI at the
# start: without avoidance the link capsules pass 91 mm into the sphere of influence (placed
# from the none run's path, which ends inside it); the elbow's self-motion avoids it.
name: panda_elbow
description: 'Franka Emika Panda, 7-DOF: the same move past a sphere beside the elbow,
  outside its SOI at the start'
arm_model: panda
initial_positions: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
start_delay: 0.5
waypoints:
- [0.307, 0.2, 0.487]
durations: [3.0]
duration: 4.0
torque_saturation: true
obstacles:
- center: [0.108, 0.26, 0.772]
  radius: 0.05
  soi_radius: 0.12
