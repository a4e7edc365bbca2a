# A right-handed person: the intent method with the scene mirrored across the person's sagittal
# plane (the box and the cube region on the person's right). The person's arm is the left arm's
# mirror image, and the estimator reads it through the mirrored (left-arm) model.
seed: 0
duration: 120.0
human:
  hand: right
scene:
  box_xy: [-0.05, -0.48]
  cube_region:
    - [-0.36, -0.52]
    - [-0.20, -0.52]
    - [0.03, -0.32]
    - [0.03, 0.05]
    - [-0.10, 0.22]
    - [-0.36, 0.22]
supervisor:
  method: !Intent {threshold: 0.05, likely_threshold: 0.2, conflict_distance: 0.10}
