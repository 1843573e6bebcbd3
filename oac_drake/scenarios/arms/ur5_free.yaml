# Universal Robots UR5, 6-DOF: a 0.2 m lateral end-effector move, no obstacle.
name: ur5_free
description: 'Universal Robots UR5, 6-DOF: a 0.2 m lateral end-effector move, no obstacle'
arm_model: ur5
initial_positions: [0.0, -1.8, 1.8, -1.57, -1.57, 0.0]
start_delay: 0.5
waypoints:
- [0.39, 0.309, 0.421]
durations: [3.0]
duration: 4.0
torque_saturation: true
