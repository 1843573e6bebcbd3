# UFactory xArm7, 7-DOF: a 0.2 m lateral end-effector move, no obstacle.
name: xarm7_free
description: 'UFactory xArm7, 7-DOF: a 0.2 m lateral end-effector move, no obstacle'
arm_model: xarm7
initial_positions: [0.0, -0.4, 0.0, 1.1, 0.0, 1.5, 0.0]
start_delay: 0.5
waypoints:
- [0.357, 0.2, 0.513]
durations: [3.0]
duration: 4.0
torque_saturation: true
