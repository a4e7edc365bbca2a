# A small, fast scene for tests: 4 cubes at explicit poses, 2 s.
seed: 1
duration: 2.0
scene:
  cube_count: 4
  cubes:
    - [-0.30, -0.10, 0.0]
    - [-0.20, 0.05, 0.4]
    - [-0.08, 0.20, -0.3]
    - [-0.30, 0.30, 0.7]
supervisor:
  method: !Hold {}
