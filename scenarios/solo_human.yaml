# The paper's "solo human" baseline: the simulated person packs all 16 cubes into the box by
# itself while the robot stays home. Everything else is the default scene.
seed: 0
duration: 120.0
supervisor:
  method: !SoloHuman {}
