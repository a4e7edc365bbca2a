"""The LeafSystems of the collaboration and their plain numerical cores."""

from systems.cache import configure_numba_cache

configure_numba_cache()
