"""A test hook for fault injection: kill the process at a named write boundary.

With the environment variable ``FA_MADDPG_FAULT=<point>:<k>`` a process kills itself with ``SIGKILL``
the ``k``-th time it reaches :func:`fault_point` ``(<point>)``. The checkpoint writer
(:mod:`~fa_maddpg.common.checkpoint`, :data:`~fa_maddpg.common.checkpoint.FAULT_POINTS`), the episode
log (``log``, after each record) and a trainer's own boundaries (the MADDPG trainer's ``summary``, before
``summary.json``) call it, so that a test can stop a run wherever a real crash could and check that the
resumed run is the uninterrupted one. Unset (always, outside such tests) it does nothing.
"""

from __future__ import annotations

import os
import signal

#: The environment variable read by :func:`fault_point`.
FAULT_ENV = "FA_MADDPG_FAULT"
_counts: dict[str, int] = {}


def fault_point(name: str, path: str | os.PathLike[str] | None = None) -> None:
    """``SIGKILL`` this process the ``k``-th time it gets here if ``FA_MADDPG_FAULT=name:k``.

    Args:
        name: The boundary.
        path: The file just written, for a boundary whose name ends in ``:mid``: it is cut to half its
            size before the kill, as a kill in the middle of writing it would leave it.
    """
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    point, _, k = spec.rpartition(":")
    if point != name:
        return
    _counts[name] = count = _counts.get(name, 0) + 1
    if str(count) != k:
        return
    if path is not None and name.endswith(":mid"):
        os.truncate(path, os.path.getsize(path) // 2)
    os.kill(os.getpid(), getattr(signal, "SIGKILL", signal.SIGTERM))
