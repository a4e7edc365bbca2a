# The contested scene (scenarios/contested.yaml) with a faster robot: twice the top TCP speed
# (2.0 m/s, the schema's limit) and acceleration (9.0 m/s^2), so its cycle is shorter than the
# person's and it is often idle when the person's reach begins: the moment a prediction can
# start it. (The safety rule still caps its speed near the person.)
seed: 0
duration: 120.0
scene:
  min_edge_gap: 0.02
  cube_region:
    - [-0.28, -0.15]
    - [-0.09, -0.15]
    - [0.03, -0.03]
    - [0.03, 0.27]
    - [-0.28, 0.27]
human:
  choice_scale: 10.0
  robot_clearance: 0.12
  # A fifth of the reaches change target part-way (no published figure; swept over 0, 0.2 and
  # 0.4 on seeds 0-2 with the intent method: 0, 8 and 15 changes in 3 runs, every run done).
  mind_change_rate: 0.2
robot:
  tcp_speed: 2.0
  tcp_acceleration: 9.0
supervisor:
  method: !Intent {threshold: 0.05, likely_threshold: 0.2, conflict_distance: 0.10}
