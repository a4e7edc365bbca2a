# A small experiment scene for tests: 4 cubes at seeded random poses (the run index moves the
# seed, so every run of `hrc experiment` gets its own layout); the experiment sets the method.
seed: 0
duration: 30.0
scene:
  cube_count: 4
supervisor:
  method: !SoloRobot {}
