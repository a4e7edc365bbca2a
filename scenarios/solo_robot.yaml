# The paper's "solo robot" baseline: the UR5e packs all 16 cubes into the box by itself, nearest
# to its base first, while the person stays home. The default scene otherwise (the seed fixes
# the layout); the run ends when every cube rests in the box and the robot is back home.
seed: 0
duration: 120.0
robot:
  # Calibrated so 16 cubes take the paper's 64.5 s (4.03 s per pick-and-place).
  tcp_speed: 1.0
  tcp_acceleration: 4.5
  grasp_dwell: 0.2
  release_dwell: 0.15
supervisor:
  method: !SoloRobot {}
simulator_config:
  target_realtime_rate: 0.0
