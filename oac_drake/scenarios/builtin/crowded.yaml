# At t = 1 s five obstacles appear (a cluster seen by a depth camera), each
# inside the sphere of influence of a different link: more constraints are
# active at once than the r = 4 spare degrees of freedom can hold (c > r).
# Under "abort" (the patent's rule) the task stops and the arm is held;
# under "closest" the four most violated constraints are kept.
name: crowded
description: five obstacles appear around the arm at once, c > r
initial_positions: [0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0]
start_delay: 0.5
waypoints:
  - [0.55, 0.3, 0.5]
durations: [3.0]
duration: 4.0
overload_policy: abort
obstacles:
  - {center: [0.0, 0.12, 0.26], radius: 0.04, soi_radius: 0.15, appear_time: 1.0}
  - {center: [0.057, 0.12, 0.445], radius: 0.04, soi_radius: 0.15, appear_time: 1.0}
  - {center: [0.176, -0.12, 0.618], radius: 0.04, soi_radius: 0.15, appear_time: 1.0}
  - {center: [0.321, 0.12, 0.668], radius: 0.04, soi_radius: 0.15, appear_time: 1.0}
  - {center: [0.503, -0.12, 0.585], radius: 0.04, soi_radius: 0.15, appear_time: 1.0}
