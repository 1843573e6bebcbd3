# Franka Emika Panda, 7-DOF: a 0.2 m lateral end-effector move, no obstacle.
name: panda_free
description: 'Franka Emika Panda, 7-DOF: a 0.2 m lateral end-effector move, no obstacle'
arm_model: panda
initial_positions: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
start_delay: 0.5
waypoints:
- [0.307, 0.2, 0.487]
durations: [3.0]
duration: 4.0
torque_saturation: true
