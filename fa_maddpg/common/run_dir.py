"""The run folder: what one training run writes, where, and how a grid of runs is laid out.

One run is one directory::

    config.json      the run's config (written at the start, atomically)
    log.jsonl        one JSON object per finished training episode (:mod:`~fa_maddpg.common.logs`)
    CURRENT          the name of the current checkpoint folder (one line, replaced atomically)
    ckpt-000012/     the resumable state (:mod:`~fa_maddpg.common.checkpoint`): state.pt, buffer.npz
                     (the replay buffer of an unfinished off-policy run) and manifest.json
    .lock            the lock a trainer holds for the life of the run (:meth:`RunDir.lock`)
    summary.json     the trainer's summary, once the run is complete
    eval.json        the execution evaluation (:mod:`~fa_maddpg.common.evaluation`)
    policy.npz       a small export of the trained policy, for committing and sharing
    log.jsonl.gz     a small packed copy of the log (:func:`fa_maddpg.common.logs.pack_log`)

Runs written before checkpoint folders (``checkpoint.pt`` with ``buffer.npz`` beside it, no ``CURRENT``)
are still read and resumed; their next checkpoint is a folder.

One trainer at a time: :meth:`RunDir.lock` takes an exclusive ``fcntl.flock`` on ``.lock`` (its holder's
pid written in it) and a second trainer on the same folder fails at once naming that pid; the lock goes
with its process, however that process ends. Taking it runs :meth:`RunDir.clean`, which removes what an
interrupted writer left: temporary files, unfinished checkpoint folders and folders ``CURRENT`` no
longer names.

A grid of runs (:mod:`~fa_maddpg.common.grid`) puts each run at
``<out>/runs/<scenario>/<algorithm>/seed<k>/`` (:func:`grid_run_dir`); :func:`find_runs` reads that layout
back.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from odg_env.io import fsync_dir, write_json_atomic

CONFIG = "config.json"
LOG = "log.jsonl"
PACKED_LOG = "log.jsonl.gz"
CHECKPOINT = "checkpoint.pt"  # the single-file checkpoint of runs written before checkpoint folders
BUFFER = "buffer.npz"
CURRENT = "CURRENT"
LOCK = ".lock"
#: How a finished checkpoint folder is named (``ckpt-<episode>`` or ``ckpt-<episode>.<n>``).
CKPT_NAME = re.compile(r"ckpt-\d{6,}(\.\d+)?")
#: The prefix of a checkpoint folder being written (``ckpt.tmp-<pid>-<n>``).
CKPT_TMP = "ckpt.tmp-"
#: A name that may become one path component: letters, digits, ``_``, ``-``, ``.``, ``+`` (not only dots).
SAFE_NAME = re.compile(r"[A-Za-z0-9_+.-]+")


class RunFolderError(ValueError):
    """A run folder that cannot be used as it is: one line naming the file and what is wrong."""


def check_name(value: Any, what: str) -> str:
    """``value`` if it can be one path component (see :data:`SAFE_NAME`), else a ``ValueError``.

    Every name read from a config or a command line that becomes a folder name goes through this, so
    that nothing (``..``, ``/``, an absolute path) can put a file outside the folder it belongs in.
    """
    if not isinstance(value, str) or not SAFE_NAME.fullmatch(value) or set(value) == {"."}:
        raise ValueError(f"{what} must be a plain name (letters, digits, '_', '-', '.', '+'), got {value!r}")
    return value


SUMMARY = "summary.json"
EVAL = "eval.json"
POLICY = "policy.npz"


@dataclass(frozen=True)
class RunDir:
    """The paths of one run directory.

    Args:
        path: The directory (created by :meth:`create`, not by the constructor).
    """

    path: Path

    def __init__(self, path: str | os.PathLike[str]) -> None:
        object.__setattr__(self, "path", Path(path))

    @property
    def config(self) -> Path:
        return self.path / CONFIG

    @property
    def log(self) -> Path:
        return self.path / LOG

    @property
    def packed_log(self) -> Path:
        return self.path / PACKED_LOG

    @property
    def current(self) -> Path:
        """The pointer file ``CURRENT``."""
        return self.path / CURRENT

    @property
    def legacy_checkpoint(self) -> Path:
        """``checkpoint.pt``, the single-file checkpoint of runs written before checkpoint folders."""
        return self.path / CHECKPOINT

    @property
    def checkpoint(self) -> Path:
        """The checkpoint to resume from: the folder ``CURRENT`` names, else ``checkpoint.pt`` (may be absent).

        Raises:
            RunFolderError: if ``CURRENT`` does not name a checkpoint folder.
        """
        if not self.current.exists():
            return self.legacy_checkpoint
        try:
            name = self.current.read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError) as err:
            raise RunFolderError(f"{self.current}: unreadable ({err})") from None
        if not CKPT_NAME.fullmatch(name):
            raise RunFolderError(f"{self.current}: {name[:60]!r} is not the name of a checkpoint folder")
        if not (self.path / name).is_dir():
            raise RunFolderError(f"{self.current} names {name}, but there is no such folder in {self.path}")
        return self.path / name

    @property
    def buffer(self) -> Path:
        """``buffer.npz`` beside a legacy ``checkpoint.pt`` (a checkpoint folder holds its own)."""
        return self.path / BUFFER

    @property
    def lock_file(self) -> Path:
        return self.path / LOCK

    @property
    def summary(self) -> Path:
        return self.path / SUMMARY

    @property
    def eval(self) -> Path:
        return self.path / EVAL

    @property
    def policy(self) -> Path:
        return self.path / POLICY

    def create(self) -> RunDir:
        """Make the directory (and its parents) if needed; returns ``self``."""
        self.path.mkdir(parents=True, exist_ok=True)
        return self

    def can_resume(self) -> bool:
        """Whether there is a checkpoint to continue from (``CURRENT`` or a legacy ``checkpoint.pt``)."""
        return self.current.exists() or self.legacy_checkpoint.exists()

    @contextmanager
    def lock(self, clean: bool = True) -> Iterator[RunDir]:
        """Hold an exclusive lock on the run (``fcntl.flock`` on ``.lock``) for the ``with`` block.

        The folder is created if needed. The holder's pid is written into the lock file; with ``clean``
        (the default) :meth:`clean` runs once the lock is held.

        Raises:
            RunFolderError: at once, naming the holder's pid, if another process holds the lock.
        """
        self.create()
        fd = os.open(self.lock_file, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            if not _try_lock(fd):
                try:
                    os.lseek(fd, 0, os.SEEK_SET)
                    holder = os.read(fd, 64).decode("ascii", "replace").strip() or "unknown"
                except OSError:
                    holder = "unknown"
                raise RunFolderError(
                    f"{self.path} is in use by another trainer (pid {holder}, lock {self.lock_file}); "
                    "wait for it to finish or give another out_dir"
                )
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, f"{os.getpid()}\n".encode("ascii"))
            if clean:
                self.clean()
            yield self
        finally:
            os.close(fd)  # (releases the lock)

    def clean(self) -> list[Path]:
        """Remove what an interrupted writer left (call while holding :meth:`lock`); returns what went.

        Temporary files of the atomic writes (``.<name>.*.tmp``), checkpoint folders being written
        (``ckpt.tmp-*``) and finished ones that ``CURRENT`` does not name (all of them when there is no
        ``CURRENT``: none was ever switched to).
        """
        if not self.path.is_dir():
            return []
        keep = self.checkpoint.name if self.current.exists() else None
        removed = []
        for p in sorted(self.path.iterdir()):
            if p.is_dir() and not p.is_symlink():
                if p.name.startswith(CKPT_TMP) or (CKPT_NAME.fullmatch(p.name) and p.name != keep):
                    shutil.rmtree(p)
                    removed.append(p)
            elif p.name.startswith(".") and p.name.endswith(".tmp") and p.name != LOCK:
                p.unlink(missing_ok=True)
                removed.append(p)
        if removed:
            fsync_dir(self.path)
        return removed

    def is_evaluated(self) -> bool:
        """Whether the run has been trained and evaluated (a grid skips it)."""
        return self.eval.exists()

    def start_fresh(self) -> None:
        """Remove what a previous run in this directory left that a new run would append to or resume."""
        self.log.unlink(missing_ok=True)
        self.buffer.unlink(missing_ok=True)
        self.current.unlink(missing_ok=True)
        self.legacy_checkpoint.unlink(missing_ok=True)
        self.summary.unlink(missing_ok=True)
        self.clean()  # (without CURRENT every checkpoint folder goes)

    def write_config(self, config: dict[str, Any]) -> None:
        write_json_atomic(self.config, config, sort_keys=True)

    def read_config(self) -> dict[str, Any]:
        """The stored ``config.json`` as a dict.

        Raises:
            FileNotFoundError: when there is none.
            RunFolderError: when it is not a JSON object.
        """
        try:
            data = json.loads(self.config.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise RunFolderError(f"{self.config}: not valid JSON ({err})") from None
        if not isinstance(data, dict):
            raise RunFolderError(f"{self.config} does not hold a JSON object")
        return data

    def write_summary(self, summary: dict[str, Any]) -> None:
        write_json_atomic(self.summary, summary, sort_keys=True)


def grid_run_dir(out: str | os.PathLike[str], scenario: str, algorithm: str, seed: int) -> Path:
    """Where a grid puts the run of ``scenario``, ``algorithm`` and ``seed`` under ``out``.

    Raises:
        ValueError: if a name is not a plain name (:func:`check_name`) or ``seed`` not an int >= 0.
    """
    return Path(out) / "runs" / grid_key(scenario, algorithm, seed)


def grid_key(scenario: Any, algorithm: Any, seed: Any) -> Path:
    """``<scenario>/<algorithm>/seed<k>``, each name checked (:func:`check_name`)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    return Path(check_name(scenario, "scenario")) / check_name(algorithm, "algorithm") / f"seed{seed}"


def _try_lock(fd: int) -> bool:
    """Take an exclusive, non-blocking lock on ``fd``; whether it was free."""
    try:
        import fcntl
    except ModuleNotFoundError:  # Windows
        import msvcrt

        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)  # type: ignore[attr-defined,unused-ignore]
        except OSError:
            return False
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def find_runs(root: str | os.PathLike[str]) -> dict[tuple[str, str], list[Path]]:
    """``(scenario, algorithm) -> [run dirs]`` under ``root`` (a grid's ``runs`` directory)."""
    out: dict[tuple[str, str], list[Path]] = {}
    for d in sorted(Path(root).glob("*/*/seed*")):
        if d.is_dir():
            out.setdefault((d.parent.parent.name, d.parent.name), []).append(d)
    return out
