# The end effector swings round the base to an azimuth of 3.08 rad. With the
# upper-arm rotation (joint 3) held by its posture row, the azimuth is joint
# 1's angle, so without the joint-limit rows joint 1 runs into its limit
# (2.96 rad). The base rotation the task asks for is redundant: swinging the
# elbow sideways through joint 3 gives the last 0.3 rad, which the
# joint-limit row frees by displacing joint 3's posture row.
name: joint_limit
description: a swing round the base that drives joint 1 into its limit unless the redundancy takes over
initial_positions: [2.3, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0]
start_delay: 0.5
waypoints:
  - [-0.5705, 0.2697, 0.4178]
  - [-0.6298, 0.0388, 0.4178]
durations: [1.5, 1.5]
duration: 4.5
arm_limit_rows: [joint_limits]
