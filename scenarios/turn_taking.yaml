# The paper's collaborative baseline: the robot starts a pick-and-place when the person starts a
# retreat (or is idle at home); the person waits while the robot is at the box.
seed: 0
duration: 120.0
supervisor:
  method: !TurnTaking {}
