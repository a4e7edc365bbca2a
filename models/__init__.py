"""The scene's models: the parametric person, the UR5e with its soft gripper, table, box and cubes.

The lowest layer of the project: kinematic constants, joint limits, frame names, default sizes
and the URDF writers. It imports neither ``systems`` nor ``diagrams``; both import it.
"""

import pathlib

PACKAGE_DIR = pathlib.Path(__file__).resolve().parent
URDF_DIR = PACKAGE_DIR / "urdf"  # the shipped URDFs and their package.xml (package hrc_models)
SURROGATE_DIR = PACKAGE_DIR / "surrogate"  # the shipped surrogate: weights and card.json
NPE_DIR = PACKAGE_DIR / "npe"  # the shipped neural posterior estimator: weights and card.json
