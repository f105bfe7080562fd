"""Atomic file writes: a result, log, checkpoint or GIF is either the old file or the complete new one.

Every writer of the project goes through :func:`atomic_path`: it yields a temporary path in the target's
folder (so the final rename stays on one filesystem), and on success renames it over the target with
``os.replace``; on any error the temporary file is removed and the target is untouched. Before the
rename the file is ``fsync``-ed, and after it its folder, so that the new file survives a power loss
(not just a killed process) once :func:`atomic_path` has returned. :func:`fsync_file` and
:func:`fsync_dir` are the two steps, for writers that build a folder of files.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_file(path: str | os.PathLike[str]) -> None:
    """Flush a written file's data to disk (``fsync``)."""
    fd = os.open(path, os.O_RDWR if os.name == "nt" else os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: str | os.PathLike[str]) -> None:
    """Flush a folder's entries (files created, renamed or removed in it) to disk; a no-op on Windows."""
    if os.name == "nt":  # no directory handles to fsync; NTFS journals its metadata
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path to write; it replaces ``path`` atomically when the block succeeds.

    Args:
        path: The final file. Its folder is created if needed.
        suffix: Ending of the temporary name (some writers pick the format from it, e.g. ``".gif"``).

    The file gets the usual mode (``0o666`` less the umask), not ``mkstemp``'s private ``0o600``. It is
    ``fsync``-ed before the rename and its folder after it.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=suffix)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        fsync_file(tmp)
        os.replace(tmp, target)
        fsync_dir(target.parent)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json_atomic(path: str | os.PathLike[str], data: Any, *, sort_keys: bool = False) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically (numpy scalars become numbers)."""
    return write_text_atomic(
        path, json.dumps(data, indent=2, sort_keys=sort_keys, default=_json_default) + "\n"
    )


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"cannot serialise {type(obj).__name__} as JSON")
