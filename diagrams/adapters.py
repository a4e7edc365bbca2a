"""The one adapter from a :class:`diagrams.scenario.Scenario` to the systems' parameters.

The scenario dataclasses own every default. Each function here reads a scenario (or one of its
sections) and fills one system's parameter class, so that the LeafSystems and the offline tools
(``hrc predict``, ``hrc evaluate-intent``) are configured the same way. The systems' own
parameter classes carry no default that disagrees (tests/test_adapters_*.py).
"""

from __future__ import annotations

# ---------------------------------------------------------------------------------------------
# Estimator, priors and onset
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# Robot controller and supervisors
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# Person, perception, segmenter and safety
# ---------------------------------------------------------------------------------------------
