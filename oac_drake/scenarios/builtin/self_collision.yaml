# The hand is brought down beside the base with the wrist bent (joint 6 at
# 1.8 rad). Holding its posture rows, the arm folds its forearm and hand down
# onto the base column; nothing but its own volume is in the way. The
# self-collision rows must hold the hand off the base even though the target
# is then out of reach.
name: self_collision
description: a reach down beside the base that folds the forearm and hand onto it without self-avoidance
initial_positions: [0.0, 0.6, 0.0, -1.4, 0.0, 1.8, 0.0]
start_delay: 0.5
waypoints:
  - [0.12, 0.0, 0.06]
durations: [2.5]
duration: 4.0
arm_limit_rows: [joint_limits, self_collision]
