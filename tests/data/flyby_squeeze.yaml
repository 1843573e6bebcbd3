name: flyby_squeeze
initial_positions:
- 0.008275137290179702
- 0.9153245874281547
- -0.24908827109625636
- -1.085945387003929
- -0.13171798359266018
- 0.846328514280803
- 0.22939181567430922
waypoints:
- - 0.6614362281903002
  - -0.19940661379577207
  - 0.490146096942072
durations:
- 2.303194829291645
duration: 2.0
description: Three spheres flying past the upper arm and forearm (from a sweep trial);
  from t = 1.34 s no acceleration within the torque and joint limits keeps every barrier.
arm_model: null
tip_frame: ee
start_delay: 0.3
obstacles:
- center:
  - 0.3004518511037937
  - 0.19411757821428066
  - 0.3519055177864172
  radius: 0.035748487770604055
  soi_radius: 0.15981941260463994
  velocity:
  - 0.025520191295046565
  - -0.07706325109525447
  - 0.1668192028158556
  appear_time: 0.0
  vanish_time: null
- center:
  - 0.6872153599495003
  - 0.16116165030883461
  - 0.8035735973753245
  radius: 0.051597281505260786
  soi_radius: 0.17666435800026903
  velocity:
  - -0.06799132349210309
  - -0.14039903224272723
  - -0.05039211656408236
  appear_time: 0.0
  vanish_time: null
- center:
  - 0.40254410210114466
  - -0.33212341902241665
  - 0.3920556705942321
  radius: 0.05493824503993383
  soi_radius: 0.15681978271705688
  velocity:
  - 0.056925461483734424
  - 0.11823890404192407
  - 0.041101654778924586
  appear_time: 0.0
  vanish_time: null
payload_mass: 0.0
control_period: 0.001
time_step: 0.001
overload_policy: abort
position_noise: 0.0
velocity_noise: 0.0
noise_seed: 0
torque_saturation: false
actuation_delay_steps: 0
