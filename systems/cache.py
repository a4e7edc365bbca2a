"""Where the project keeps what it computes once and reuses: a user cache directory.

``$HRC_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/hrc-intent``, else ``~/.cache/hrc-intent``
(the XDG Base Directory convention). Nothing is ever written into the source tree, so an
installed, read-only package works and a clone stays clean. Numba's compiled-kernel cache goes to
``<cache>/numba`` unless ``$NUMBA_CACHE_DIR`` says otherwise.
"""

from __future__ import annotations

import os
import pathlib
import sys


def cache_dir() -> pathlib.Path:
    """The project's cache directory (not created here)."""
    override = os.environ.get("HRC_CACHE_DIR")
    if override:
        return pathlib.Path(override).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache"
    return pathlib.Path(base).expanduser() / "hrc-intent"


def configure_numba_cache() -> str:
    """Point numba's on-disk kernel cache at ``<cache>/numba`` unless the user chose a place.

    Must run before any ``numba.njit(cache=True)`` decorator: ``systems/__init__.py`` calls it,
    so every module of the package is covered. Returns the directory in use.
    """
    path = os.environ.setdefault("NUMBA_CACHE_DIR", str(cache_dir() / "numba"))
    numba = sys.modules.get("numba")
    if numba is not None:  # imported already: its config was read from the environment then
        numba.config.CACHE_DIR = path
    return path
