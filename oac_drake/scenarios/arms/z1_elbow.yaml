# Unitree Z1, 6-DOF: the same move past a sphere beside the elbow, outside its SOI at the start: without avoidance link 3 passes 51 mm into the
# sphere of influence (placed from the qp free run's path); the elbow's self-motion avoids it.
name: z1_elbow
description: 'Unitree Z1, 6-DOF: the same move past a sphere beside the elbow, outside
  its SOI at the start'
arm_model: z1
initial_positions: [0.0, 1.2, -1.2, -0.3, 0.0, 0.0]
start_delay: 0.5
waypoints:
- [0.254, 0.2, 0.537]
durations: [3.0]
duration: 4.0
torque_saturation: true
obstacles:
- center: [0.077, 0.174, 0.478]
  radius: 0.05
  soi_radius: 0.15
