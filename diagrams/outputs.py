"""Output paths proven usable before any long work, and files written whole or not at all.

:func:`writable_folder` and :func:`writable_file` create what is missing and write (then remove)
a probe file, so a read-only folder, a file where a folder belongs or a folder where a file
belongs is refused in one line before a run starts, whoever runs it (permissions alone do not
tell: root ignores them, a read-only mount does not). :func:`atomic_path` writes through a
temporary file beside the target and renames it into place, so an interrupted or failed write
leaves neither half a file nor the temporary one.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import tempfile
from collections.abc import Iterator
from pathlib import Path

from diagrams.errors import ScenarioError


def _name(path: Path, flag: str) -> str:
    return f"{flag} {path}" if flag else str(path)


def writable_folder(path, flag: str = "") -> Path:
    """``path`` as a folder that exists (made here) and takes new files; raises
    :class:`ScenarioError` naming ``flag`` and the path otherwise."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ScenarioError(f"{_name(path, flag)}: not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ScenarioError(f"{_name(path, flag)}: cannot create it: {e.strerror}") from None
    try:
        with tempfile.NamedTemporaryFile(dir=path, prefix=".probe.", suffix=".tmp"):
            pass
    except OSError as e:
        raise ScenarioError(f"{_name(path, flag)}: not writable: {e.strerror}") from None
    return path


def writable_file(path, flag: str = "") -> Path:
    """``path`` as a file that may be written: not a folder, in a folder that takes new files."""
    path = Path(path)
    if path.is_dir():
        raise ScenarioError(f"{_name(path, flag)}: is a directory, not a file")
    try:
        writable_folder(path.parent)
    except ScenarioError as e:
        problem = str(e).split(": ", 1)[1]
        raise ScenarioError(f"{_name(path, flag)}: {problem} (its folder {path.parent})") from None
    return path


@contextlib.contextmanager
def atomic_path(path, suffix: str = "") -> Iterator[Path]:
    """A temporary path beside ``path`` to write; renamed onto ``path`` when the block ends
    normally, removed when it raises (``suffix``: for writers that append one, e.g. ``.npz``)."""
    path = Path(path)
    # Named, not made (mkstemp's file would keep mode 0600): the writer creates it as usual.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def save_figure(fig, path, dpi: int) -> None:
    """Writes a matplotlib figure whole (its format from the suffix, PNG without one), the folder
    made first; the figure is closed by the caller."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=path.suffix) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix[1:] or "png")
