# A ball comes at the forearm at 0.3 m/s, seen only through a 30 Hz depth
# camera: the controllers get the camera's points (PointCloudObstacles),
# never the ball itself. Without avoidance its path crosses the forearm; the
# clearance is measured to the real ball in SceneGraph. Points move with their
# cluster's velocity between frames: held, they step 1 cm toward the arm each
# frame, and the constraint rows' torque steps with them.
name: camera_ball
description: a ball coming at the forearm at 0.3 m/s, seen only through a 30 Hz depth camera
initial_positions: [0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0]
start_delay: 0.5
waypoints:
  - [0.62, 0.05, 0.42]
durations: [3.0]
duration: 4.0
obstacle_source: camera
obstacles:
  - center: [0.42, 0.55, 0.68]   # its path passes 6 cm above the forearm's middle
    velocity: [0.0, -0.3, 0.0]
    radius: 0.05
    soi_radius: 0.19
camera:
  position: [0.5, -1.4, 1.3]     # on the arm's side: it sees the face the ball turns to the arm
  target: [0.4, 0.2, 0.6]
  width: 320
  height: 240
  fov_y: 0.9
  rate: 30.0
  depth_range: [0.2, 4.0]
  workspace_min: [-0.4, -0.7, 0.05]
  workspace_max: [1.0, 0.9, 1.3]
  voxel_size: 0.02
  point_soi: 0.14
  max_points: 256
  self_margin: 0.03
  cluster_distance: 0.05
  cluster_velocity: true   # each cluster moves with its tracked (filtered) velocity ...
  predict: true            # ... between frames too, not held where the frame saw it
