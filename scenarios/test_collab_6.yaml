# A small collaborative scene for tests: 6 cubes at seeded random poses; the method is set by
# the test (--set supervisor.method=... is not possible for a tagged union, so tests replace it).
seed: 3
duration: 40.0
scene:
  cube_count: 6
human:
  # The person chooses its next cube only once its hand is home and stands still for its whole
  # look: slower than the default person, so that on six cubes the robot, held back by the
  # safety rule while the person works beside it, still gets more than one cycle and its
  # anticipation (FD) is measured.
  gaze_next_lead: 0.0
supervisor:
  method: !TurnTaking {}
