# The arm reaches past the edge of a table top into the space above a bin;
# without avoidance the upper arm sweeps through the table's corner. The
# shapes are SceneGraph geometry and SceneGraphObstacles feeds the controllers.
name: table_and_bin
description: reaching past a box table's edge over a bin, obstacles read from SceneGraph
initial_positions: [0.0, 0.6, 0.0, -1.4, 0.0, 0.9, 0.0]
start_delay: 0.5
waypoints:
  - [0.55, 0.3, 0.5]
durations: [3.0]
duration: 4.0
obstacle_source: scene
obstacles:
  - kind: box          # the table top, its corner in the upper arm's path
    center: [0.3, 0.25, 0.75]
    size: [0.2, 0.2, 0.04]
    soi_margin: 0.1
    cover_margin: 0.01
  - kind: box          # the bin's floor
    center: [0.55, 0.3, 0.2]
    size: [0.25, 0.25, 0.02]
    soi_margin: 0.06
    cover_margin: 0.01
  - kind: box          # the bin's walls
    center: [0.55, 0.17, 0.26]
    size: [0.25, 0.01, 0.12]
    soi_margin: 0.06
  - kind: box
    center: [0.55, 0.43, 0.26]
    size: [0.25, 0.01, 0.12]
    soi_margin: 0.06
  - kind: box
    center: [0.42, 0.3, 0.26]
    size: [0.01, 0.25, 0.12]
    soi_margin: 0.06
  - kind: box
    center: [0.68, 0.3, 0.26]
    size: [0.01, 0.25, 0.12]
    soi_margin: 0.06
