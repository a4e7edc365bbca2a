# The default scene: 16 cubes, the shared box, the person (H = 1.69 m) at the table's -x end and
# the UR5e at its +x end. Every field not given here keeps the default of diagrams/scenario.py.
seed: 0
duration: 120.0
scene:
  table_size: [0.9, 1.2]
  table_height: 0.90
  box_xy: [-0.05, 0.48]
  box_inner_size: [0.26, 0.26, 0.10]
  cube_count: 16
  cube_size: 0.045
  min_edge_gap: 0.05
  # The region both arms reach (convex, counter-clockwise, world x y); cubes spawn inside it.
  cube_region:
    - [-0.36, -0.22]
    - [-0.10, -0.22]
    - [0.03, -0.05]
    - [0.03, 0.32]
    - [-0.20, 0.52]
    - [-0.36, 0.52]
human:
  height: 1.69
  base_xy: [-0.60, 0.0]
  base_yaw: 0.0
robot:
  base_xyz: [0.33, 0.0, 0.0]
supervisor:
  method: !Hold {}
plant_config:
  time_step: 0.008333333333333333  # 1/120 s: steps with the human-arm generator (120 Hz)
  discrete_contact_approximation: sap
  contact_model: point
simulator_config:
  target_realtime_rate: 0.0
