# A contested scene: the 16 cubes clustered in the middle of the shared region, between the
# person and the robot (a 31 x 42 cm patch instead of the default 39 x 74 cm region; 16 cubes
# fit there only with 2 cm edge gaps instead of 5 cm), and a person who chooses nearly
# uniformly among every cube it may take (choice_scale 10 m: weights within 4 % of each other),
# commits to cubes nearer the robot's tool (robot_clearance 0.12 m instead of 0.20 m) and
# sometimes changes its mind mid-reach (mind_change_rate). The method is Intent;
# `hrc experiment --scenario scenarios/contested.yaml --methods ...` replaces it.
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
supervisor:
  # conflict_distance 0.15 was chosen on tuning layouts 100-104 (docs/decisions.md); phase_only
  # and oracle run the same rules (hrc experiment carries them over).
  method: !Intent {threshold: 0.05, likely_threshold: 0.2, conflict_distance: 0.15}
