# The contested scene (scenarios/contested.yaml) with a faster robot and a slower person, so
# the robot is more often free while the person reaches: the moment only a prediction tells it
# which cubes are safe. The robot has twice the top TCP speed (2.0 m/s, the schema's limit) and
# acceleration (9.0 m/s^2), though the safety rule still caps its speed near the person; the
# person takes 1.5 times as long for every movement (reaches of 0.9-1.65 s). On seeds 0-2 with
# the intent method, 13 of 25 robot cycles started during a person's reach (0 of 19 on
# contested.yaml, 4 of 22 with the faster robot alone); the robot was idle at none of the
# person's 24 reach onsets (it starts its next cube at once: RI 0.03 s).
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
  movement_time_scale: 1.5
robot:
  tcp_speed: 2.0
  tcp_acceleration: 9.0
supervisor:
  # conflict_distance 0.15 was chosen on tuning layouts 100-104 (docs/decisions.md); phase_only
  # and oracle run the same rules (hrc experiment carries them over).
  method: !Intent {threshold: 0.05, likely_threshold: 0.2, conflict_distance: 0.15}
