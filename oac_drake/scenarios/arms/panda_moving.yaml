# Franka Emika Panda, 7-DOF: the elbow move while a sphere sweeps across the
# elbow's path at 0.1 m/s, past the spot of panda_elbow's sphere at t = 1.4 s; without
# avoidance the link capsules pass 176 mm into its 0.15 m sphere of influence.
name: panda_moving
description: 'Franka Emika Panda, 7-DOF: the same move while a sphere sweeps across
  the elbow at 0.1 m/s'
arm_model: panda
initial_positions: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
start_delay: 0.5
waypoints:
- [0.307, 0.2, 0.487]
durations: [3.0]
duration: 4.0
torque_saturation: true
obstacles:
- center: [0.108, 0.4, 0.772]
  velocity: [0.0, -0.1, 0.0]
  radius: 0.05
  soi_radius: 0.15
