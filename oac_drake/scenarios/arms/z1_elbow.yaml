# Unitree Z1, 6-DOF: the same move past a sphere beside the wrist, outside its SOI
# at the start and at the end: without avoidance link 5's capsule passes 30 mm into the
# sphere of influence mid-move (placed from the none run's path); a 6-DOF arm with a
# position task has no elbow self-motion to spare, so the wrist's self-motion avoids it.
name: z1_elbow
description: 'Unitree Z1, 6-DOF: the same move past a sphere beside the
  wrist, outside its SOI at the start and at the end'
arm_model: z1
initial_positions: [0.0, 1.2, -1.2, -0.3, 0.0, 0.0]
start_delay: 0.5
waypoints:
- [0.254, 0.2, 0.537]
durations: [3.0]
duration: 4.0
torque_saturation: true
obstacles:
- center: [0.35, 0.19, 0.438]
  radius: 0.05
  soi_radius: 0.09
