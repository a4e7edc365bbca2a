# A small collaborative scene for tests: 6 cubes at seeded random poses; the method is set by
# the test (--set supervisor.method=... is not possible for a tagged union, so tests replace it).
seed: 3
duration: 40.0
scene:
  cube_count: 6
supervisor:
  method: !TurnTaking {}
