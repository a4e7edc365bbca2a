# A small solo_human scene for tests: 6 cubes at seeded random poses in the default region.
seed: 3
duration: 40.0
scene:
  cube_count: 6
supervisor:
  method: !SoloHuman {}
