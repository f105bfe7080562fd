"""Per-episode training logs: JSON Lines, appended while a run trains, cut back when it resumes.

``log.jsonl`` holds one JSON object per finished training episode, in order, with ``episode`` (1-based)
first. The log is written through an open file (fast) and synced to disk before every checkpoint, so a
checkpoint never covers episodes that are not on disk; after an interruption the lines beyond the
checkpoint are dropped by :func:`truncate_log` and written again by the resumed run. :func:`pack_log`
writes a small rounded copy, ``log.jsonl.gz``, that :func:`read_log` reads in place of a missing log.
"""

from __future__ import annotations

import gzip
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from fa_maddpg.common.faults import fault_point
from fa_maddpg.common.run_dir import RunFolderError
from odg_env.io import atomic_path, write_text_atomic


class EpisodeLog:
    """An append-only JSON Lines log, open for the whole training loop.

    Args:
        path: The log file; appended to (created when missing).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 (kept open for the whole loop)

    def write(self, record: dict[str, Any]) -> None:
        """Append one record as one line."""
        self._file.write(json.dumps(record) + "\n")
        fault_point("log")

    def flush(self) -> None:
        self._file.flush()

    def sync(self) -> None:
        """Flush and ``fsync``: everything written so far is on disk (call before a checkpoint)."""
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> EpisodeLog:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def truncate_log(path: str | os.PathLike[str], keep: int) -> None:
    """Keep the first ``keep`` episode lines of a log (those covered by the checkpoint), atomically.

    Each kept line must be the JSON record of its episode (``"episode": i`` on line ``i``).

    Raises:
        RunFolderError: (a ``ValueError``) if the log is missing, shorter than ``keep`` lines, or garbled
            in them.
    """
    p = Path(path)
    if not p.exists():
        if keep:
            raise RunFolderError(f"checkpoint covers {keep} episodes but {p} is missing")
        return
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as err:
        raise RunFolderError(f"{p}: not UTF-8 text ({err})") from None
    if len(lines) < keep:
        raise RunFolderError(f"{p} has {len(lines)} episodes, the checkpoint covers {keep}")
    for i, line in enumerate(lines[:keep], 1):
        rec = _parse(line, p, i)
        if rec.get("episode") != i:
            raise RunFolderError(
                f"{p}:{i}: expected the record of episode {i}, got episode {rec.get('episode')!r}"
            )
    write_text_atomic(p, "".join(line + "\n" for line in lines[:keep]))


def _parse(line: str, path: Path, lineno: int) -> dict[str, Any]:
    try:
        rec = json.loads(line)
    except json.JSONDecodeError as err:
        raise RunFolderError(f"{path}:{lineno}: not a JSON record ({err.msg})") from None
    if not isinstance(rec, dict):
        raise RunFolderError(f"{path}:{lineno}: not a JSON object")
    return rec


def read_log(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Episode records of ``log.jsonl`` (or of its packed copy ``log.jsonl.gz`` when the log is missing).

    Raises:
        RunFolderError: (a ``ValueError``) naming the file and line of a record that is not a JSON object.
    """
    p = Path(path)
    if not p.exists() and p.with_name(p.name + ".gz").exists():
        p = p.with_name(p.name + ".gz")
        try:
            with gzip.open(p, "rt", encoding="utf-8") as f:
                lines = f.read().splitlines()
        except (OSError, EOFError, UnicodeDecodeError) as err:
            raise RunFolderError(f"{p}: not a readable gzip text file ({err})") from None
    else:
        try:
            lines = p.read_text(encoding="utf-8").splitlines()
        except UnicodeDecodeError as err:
            raise RunFolderError(f"{p}: not UTF-8 text ({err})") from None
    return [_parse(line, p, i) for i, line in enumerate(lines, 1) if line.strip()]


def stored_share(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The replay data of a run from its episode log: transitions stored and their share of all steps.

    Returns ``{"stored": <transitions stored>, "stored_fraction": <stored / environment steps>}`` over the
    logged episodes (``stored_fraction`` is NaN for a log without steps); ``stored`` is ``None`` and the
    fraction NaN when the log predates the ``stored`` field.
    """
    if any("stored" not in r for r in records):
        return {"stored": None, "stored_fraction": math.nan}
    stored = sum(int(r["stored"]) for r in records)
    steps = sum(int(r["length"]) for r in records)
    return {"stored": stored, "stored_fraction": stored / steps if steps else math.nan}


def has_log(d: str | os.PathLike[str]) -> bool:
    """Whether run directory ``d`` has a log or its packed copy."""
    return (Path(d) / "log.jsonl").exists() or (Path(d) / "log.jsonl.gz").exists()


def pack_log(
    path: str | os.PathLike[str],
    fields: Sequence[str],
    digits: int = 3,
    dest: str | os.PathLike[str] | None = None,
) -> Path:
    """Write a small gzipped copy of a log: only ``fields`` (those present), floats rounded to ``digits``.

    Args:
        path: The ``log.jsonl`` to pack.
        fields: Keys kept, in this order.
        digits: Decimals kept of every float.
        dest: Destination; default ``path`` with ``.gz`` appended. The gzip header has no time stamp, so the
            same log always packs to the same bytes.
    """
    lines = []
    for rec in read_log(path):
        small = {k: rec[k] for k in fields if k in rec}
        lines.append(
            json.dumps({k: round(v, digits) if isinstance(v, float) else v for k, v in small.items()})
        )
    data = gzip.compress(("\n".join(lines) + "\n").encode("utf-8"), mtime=0)
    target = Path(dest) if dest is not None else Path(path).with_name(Path(path).name + ".gz")
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)
    return target
