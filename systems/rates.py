"""The rates the systems run at by default, in one place.

The scenario owns the values a run uses (``estimator.observation_rate_hz``,
``robot.control_period``); these constants are the systems' defaults and must equal the
scenario's (tests/test_adapters_*.py).
"""

OBSERVATION_RATE = 30.0  # Hz: mocap, gaze, object detections and estimator updates
OBSERVATION_PERIOD = 1.0 / OBSERVATION_RATE  # s
CONTROL_PERIOD = 0.01  # s: the robot controller and its supervisors (100 Hz)
