# Unitree Z1, 6-DOF: a 0.2 m lateral end-effector move, no obstacle.
name: z1_free
description: 'Unitree Z1, 6-DOF: a 0.2 m lateral end-effector move, no obstacle'
arm_model: z1
initial_positions: [0.0, 1.2, -1.2, -0.3, 0.0, 0.0]
start_delay: 0.5
waypoints:
- [0.254, 0.2, 0.537]
durations: [3.0]
duration: 4.0
torque_saturation: true
