# Anticipation: the robot reads the person's reach target from the ABC posterior (mocap, gaze,
# objects) and starts its own pick-and-place during the person's reach, on a cube away from the
# likely target; it carries into the box only while the person is not grasping, transporting or
# releasing.
seed: 0
duration: 120.0
supervisor:
  method: !Intent {threshold: 0.05, likely_threshold: 0.2, conflict_distance: 0.10}
