"""Atomic files and crash-safe checkpoints, the part that does not depend on the algorithm.

Every file a run writes goes to a temporary file in the same directory first, is ``fsync``-ed and is then
moved into place with ``os.replace`` (:mod:`odg_env.io`), so an interrupted run never leaves a
half-written log, config or result.

**A checkpoint is one unit.** :func:`save_checkpoint` writes its parts into a fresh folder
``ckpt.tmp-<pid>-<n>/``::

    state.pt        torch.save of the trainer's state (see below)
    buffer.npz      the arrays too large for state.pt (a replay buffer), when there are any
    manifest.json   written last: format, episode (and env_steps) counters, and the size and SHA-256 of
                    each part and of the prefix of log.jsonl the checkpoint covers

then ``fsync``-s each file and the folder, renames the folder to ``ckpt-<episode>/`` and switches to it
by replacing the one-line pointer file ``CURRENT`` atomically; only then is the previous checkpoint
folder removed. A kill at any point leaves ``CURRENT`` naming either the old complete checkpoint or the
new complete one, never a mix; what the kill left half-done is removed by
:meth:`~fa_maddpg.common.run_dir.RunDir.clean` when the next trainer takes the run's lock. Resuming
(:func:`open_checkpoint`) verifies the manifest (each part's size and SHA-256, the counters) and
:meth:`Checkpoint.restore_log` verifies the log's covered prefix and cuts the log back to it; anything
that does not match is refused with a :class:`CheckpointError`, one line naming the file and what is wrong.

``state.pt`` holds a dict of tensors, numbers, strings, lists and dicts only, so that
``torch.load(..., weights_only=True)`` reads it without unpickling code. Every state has these keys
(format :data:`FORMAT`); a trainer adds its own (for the MADDPG trainer see :mod:`fa_maddpg.train`):

==============  =============================================================================
``format``      :data:`FORMAT`
``config``      the run's config as a dict (``config.to_dict()``)
``episode``     training episodes finished
``complete``    whether the run has reached its episode budget
``summary``     the trainer's summary of a complete run (``{}`` before)
``sim``         the simulator state, :func:`sim_state` (arrays as tensors, each world's generator)
``accum``       per-world loop state (the running episodes' accumulators, :mod:`.episodes`)
==============  =============================================================================

Runs written before checkpoint folders (one ``checkpoint.pt`` of the same state, ``buffer.npz`` beside
it) are read and resumed as they are; they have no manifest to verify.

**Fault injection (a test hook).** With the environment variable ``FA_MADDPG_FAULT=<point>:<k>`` the
process kills itself with ``SIGKILL`` the ``k``-th time it reaches the write boundary ``<point>``
(:func:`~fa_maddpg.common.faults.fault_point`; the names are :data:`FAULT_POINTS`; a ``...:mid`` point first cuts the part just
written to half its size, as a kill in the middle of writing it would leave it). Unset, it costs one
dictionary look-up per boundary. ``tests/test_fa_maddpg_safety.py`` kills training runs at every boundary
and checks that each resumed run equals the uninterrupted one bit for bit.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import shutil
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fa_maddpg.common.faults import fault_point
from fa_maddpg.common.run_dir import CHECKPOINT, CKPT_TMP, RunDir, RunFolderError
from odg_env import BatchedODG
from odg_env._extras import raise_missing_extra
from odg_env.io import atomic_path, fsync_dir, fsync_file, write_json_atomic, write_text_atomic

try:  # the train extra
    import torch
except ModuleNotFoundError as err:
    raise_missing_extra(err, "train", "fa_maddpg")

#: Format of the state dict (``state.pt``, or a legacy ``checkpoint.pt``).
FORMAT = 1
#: Format of a checkpoint folder's ``manifest.json``.
MANIFEST_FORMAT = 2
STATE = "state.pt"
ARRAYS = "buffer.npz"
MANIFEST = "manifest.json"

#: The write boundaries of :func:`save_checkpoint`, in order, for ``FA_MADDPG_FAULT`` (a trainer may add
#: its own, e.g. the MADDPG trainer's ``summary`` before ``summary.json``; the log has ``log``).
FAULT_POINTS = (
    "begin",
    "state.pt:mid",
    "state.pt:written",
    "buffer.npz:mid",
    "buffer.npz:written",
    "manifest.json:mid",
    "manifest.json:written",
    "renamed",
    "switched",
    "cleaned",
)


class CheckpointError(RunFolderError):
    """A checkpoint (or a log it covers) that is corrupt or does not belong: one line naming the file."""


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    write_text_atomic(path, text)


def atomic_write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as JSON (keys sorted) to ``path`` atomically."""
    write_json_atomic(path, data, sort_keys=True)


def atomic_torch_save(path: str | os.PathLike[str], obj: Any) -> None:
    """``torch.save(obj)`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


def atomic_savez(path: str | os.PathLike[str], arrays: Mapping[str, Any]) -> None:
    """``numpy.savez`` of ``arrays`` (uncompressed) to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)


def load_arrays(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The arrays of an ``.npz`` file (no pickles).

    Raises:
        CheckpointError: if the file is not a readable ``.npz`` of arrays.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise
    except Exception as err:  # BadZipFile, EOFError, ValueError (pickled objects), OSError ...
        raise CheckpointError(f"{path}: not a readable .npz file ({_why(err)})") from None


def sha256_file(path: str | os.PathLike[str], size: int | None = None) -> str:
    """SHA-256 (hex) of a file, or of its first ``size`` bytes."""
    h = hashlib.sha256()
    left = size
    with open(path, "rb") as f:
        while left is None or left > 0:
            chunk = f.read(1 << 20 if left is None else min(1 << 20, left))
            if not chunk:
                break
            h.update(chunk)
            if left is not None:
                left -= len(chunk)
    return h.hexdigest()


def _why(err: BaseException) -> str:
    text = " ".join(str(err).split())[:160]
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


@dataclass(frozen=True)
class Checkpoint:
    """A checkpoint found on disk, its manifest verified by :func:`open_checkpoint`.

    Attributes:
        path: The checkpoint folder (``ckpt-<episode>/``), or a legacy ``checkpoint.pt``.
        manifest: The folder's ``manifest.json`` (``None`` for a legacy file).
    """

    path: Path
    manifest: dict[str, Any] | None

    @property
    def state_file(self) -> Path:
        return self.path / STATE if self.manifest is not None else self.path

    @property
    def arrays_file(self) -> Path:
        return self.path / ARRAYS if self.manifest is not None else self.path.parent / ARRAYS

    def _check_part(self, name: str) -> Path:
        assert self.manifest is not None
        p = self.path / name
        want = self.manifest["parts"][name]
        if sha256_file(p) != want["sha256"]:
            raise CheckpointError(
                f"{p}: SHA-256 does not match {self.path / MANIFEST} (corrupt, or a part of another checkpoint)"
            )
        return p

    def state(self, map_location: str | torch.device = "cpu") -> dict[str, Any]:
        """The state dict (``weights_only=True``), checked against the manifest.

        Raises:
            CheckpointError: a part that does not match its manifest, or a file that is not a checkpoint.
        """
        p = self._check_part(STATE) if self.manifest is not None else self.state_file
        try:
            data = torch.load(p, map_location=map_location, weights_only=True)
        except Exception as err:  # a truncated or garbled file: EOFError, RuntimeError, UnpicklingError
            raise CheckpointError(f"{p}: not a readable checkpoint ({_why(err)})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise CheckpointError(f"{p} is not an fa_maddpg checkpoint of format {FORMAT}")
        if self.manifest is not None and data.get("episode") != self.manifest["episode"]:
            raise CheckpointError(
                f"{p}: episode {data.get('episode')!r}, but {self.path / MANIFEST} says "
                f"{self.manifest['episode']}"
            )
        return data

    def arrays(self) -> dict[str, Any] | None:
        """The arrays saved with the checkpoint (a replay buffer), checked; ``None`` when there are none.

        Raises:
            CheckpointError: a part that does not match its manifest, or an unreadable file.
        """
        if self.manifest is None:
            p = self.arrays_file
            return load_arrays(p) if p.exists() else None
        if ARRAYS not in self.manifest["parts"]:
            return None
        return load_arrays(self._check_part(ARRAYS))

    def restore_log(self, log: str | os.PathLike[str], episode: int) -> None:
        """Cut ``log`` back to the episodes this checkpoint covers, after checking that they are its own.

        Args:
            log: The run's ``log.jsonl``.
            episode: The checkpoint's episode count (a legacy checkpoint has no log digest: its first
                ``episode`` lines are kept, each checked to be that episode's JSON record).

        Raises:
            CheckpointError: a log that is missing, shorter than the checkpoint, or different in the part
                the checkpoint covers.
        """
        from fa_maddpg.common.logs import truncate_log

        p = Path(log)
        if self.manifest is None:
            truncate_log(p, episode)
            return
        want = self.manifest["log"]
        n = int(want["bytes"])
        if n == 0:
            if p.exists():
                write_text_atomic(p, "")
            return
        if not p.is_file():
            raise CheckpointError(
                f"{p} is missing; the checkpoint {self.path.name} covers {episode} episodes"
            )
        size = p.stat().st_size
        if size < n:
            raise CheckpointError(
                f"{p} has {size} bytes, shorter than the {n} bytes ({episode} episodes) that "
                f"{self.path.name} covers"
            )
        if sha256_file(p, n) != want["sha256"]:
            raise CheckpointError(
                f"{p}: its first {episode} episodes differ from those {self.path.name} covers "
                "(SHA-256 mismatch: garbled, or the log of another run)"
            )
        if size > n:  # episodes logged after the checkpoint: written again by the resumed run
            with atomic_path(p) as tmp, open(p, "rb") as src, open(tmp, "wb") as dst:
                left = n
                while left > 0:
                    chunk = src.read(min(1 << 20, left))
                    dst.write(chunk)
                    left -= len(chunk)


def open_checkpoint(path: str | os.PathLike[str]) -> Checkpoint:
    """Find the checkpoint at ``path`` and verify its manifest (parts present, sizes, counters).

    Args:
        path: A run directory (the folder its ``CURRENT`` names, else its legacy ``checkpoint.pt``), a
            checkpoint folder, or a legacy ``checkpoint.pt``.

    Raises:
        FileNotFoundError: if there is no checkpoint.
        CheckpointError: a ``CURRENT``, manifest or part that is corrupt or does not match (the SHA-256 of
            each part is checked when it is read, by :meth:`Checkpoint.state` and :meth:`Checkpoint.arrays`).
    """
    p = Path(path)
    if p.is_dir() and not (p / MANIFEST).exists():
        p = RunDir(p).checkpoint
    if p.is_file():
        return Checkpoint(p, None)
    if not p.is_dir():
        raise FileNotFoundError(f"no checkpoint at {p}")
    mp = p / MANIFEST
    if not mp.is_file():
        raise CheckpointError(f"{mp} is missing: {p} is not a complete checkpoint")
    try:
        manifest = json.loads(mp.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CheckpointError(f"{mp}: not valid JSON ({_why(err)})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise CheckpointError(f"{mp} is not a checkpoint manifest of format {MANIFEST_FORMAT}")
    try:
        parts = manifest["parts"]
        episode, log = manifest["episode"], manifest["log"]
        ok = (
            isinstance(episode, int)
            and isinstance(parts, dict)
            and STATE in parts
            and all(isinstance(v["bytes"], int) and isinstance(v["sha256"], str) for v in parts.values())
            and isinstance(log["bytes"], int)
            and isinstance(log["sha256"], str)
        )
    except (KeyError, TypeError):
        ok = False
    if not ok:
        raise CheckpointError(f"{mp}: missing or malformed fields (format, episode, parts, log)")
    for name, want in parts.items():
        if name not in (STATE, ARRAYS):
            raise CheckpointError(f"{mp}: unknown part {name!r}")
        part = p / name
        if not part.is_file():
            raise CheckpointError(f"{part} is missing (listed in {mp})")
        if part.stat().st_size != want["bytes"]:
            raise CheckpointError(
                f"{part} has {part.stat().st_size} bytes, {mp} says {want['bytes']} (truncated or replaced)"
            )
    return Checkpoint(p, manifest)


def load_checkpoint(path: str | os.PathLike[str], map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint's state (``weights_only=True``), verified against its manifest.

    Args:
        path: A run directory, a checkpoint folder or a legacy ``checkpoint.pt``
            (:func:`open_checkpoint`).
        map_location: Where the tensors go.

    Raises:
        FileNotFoundError: if there is no checkpoint.
        CheckpointError: (a ``ValueError``) if it is corrupt, does not match its manifest, or is not a
            checkpoint of format :data:`FORMAT`.
    """
    return open_checkpoint(path).state(map_location)


def load_checkpoint_arrays(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The arrays saved with a checkpoint (:func:`save_checkpoint`'s ``arrays``), verified; or ``None``."""
    return open_checkpoint(path).arrays()


def _write_part(folder: Path, name: str, write: Any) -> dict[str, Any]:
    p = folder / name
    write(p)
    fault_point(f"{name}:mid", p)
    fsync_file(p)
    fault_point(f"{name}:written")
    return {"bytes": p.stat().st_size, "sha256": sha256_file(p)}


_tmp_counter = itertools.count()


def save_checkpoint(run: RunDir, state: dict[str, Any], arrays: Mapping[str, Any] | None = None) -> Path:
    """Write ``state`` (format key added) and ``arrays`` as one checkpoint of ``run`` and switch to it.

    The parts go into a fresh folder, then the manifest (with the size and SHA-256 of each part, the
    ``episode`` and ``env_steps`` counters of ``state``, and the digest of ``run.log`` as it is now: sync
    the log first), everything ``fsync``-ed; the folder is renamed to ``ckpt-<episode>`` and ``CURRENT``
    replaced atomically to name it; then the previous checkpoint (and a legacy ``checkpoint.pt`` and
    ``buffer.npz``) is removed. Hold :meth:`RunDir.lock` while calling it.

    Args:
        run: The run folder.
        state: The trainer's state; must have ``episode`` (an int).
        arrays: Large arrays (a replay buffer), saved as ``buffer.npz``; ``None`` for none (a finished run).

    Returns:
        The new checkpoint folder.
    """
    fault_point("begin")
    episode = state["episode"]
    if isinstance(episode, bool) or not isinstance(episode, int) or episode < 0:
        raise ValueError(f"state['episode'] must be an int >= 0, got {episode!r}")
    try:
        old: Path | None = run.checkpoint if run.current.exists() else None
    except RunFolderError:
        old = None  # a garbled pointer: the new checkpoint replaces it
    tmp = run.path / f"{CKPT_TMP}{os.getpid()}-{next(_tmp_counter)}"
    tmp.mkdir(parents=True)
    try:
        parts = {STATE: _write_part(tmp, STATE, lambda p: torch.save({"format": FORMAT, **state}, p))}
        if arrays is not None:

            def savez(p: Path) -> None:
                with open(p, "wb") as f:
                    np.savez(f, **arrays)

            parts[ARRAYS] = _write_part(tmp, ARRAYS, savez)
        log_bytes = run.log.stat().st_size if run.log.is_file() else 0
        manifest = {
            "format": MANIFEST_FORMAT,
            "episode": episode,
            "env_steps": state.get("env_steps"),
            "complete": bool(state.get("complete", False)),
            "parts": parts,
            "log": {"bytes": log_bytes, "sha256": sha256_file(run.log, log_bytes) if log_bytes else ""},
        }
        mp = tmp / MANIFEST
        mp.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        fault_point(f"{MANIFEST}:mid", mp)
        fsync_file(mp)
        fault_point(f"{MANIFEST}:written")
        fsync_dir(tmp)
        names = itertools.chain(
            [f"ckpt-{episode:06d}"], (f"ckpt-{episode:06d}.{i}" for i in itertools.count(1))
        )
        final = next(run.path / name for name in names if not (run.path / name).exists())
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    fsync_dir(run.path)
    fault_point("renamed")
    write_text_atomic(run.current, final.name + "\n")  # the switch
    fault_point("switched")
    if old is not None and old != final and old.is_dir():
        shutil.rmtree(old)
    for legacy in (run.path / CHECKPOINT, run.buffer):
        legacy.unlink(missing_ok=True)
    fsync_dir(run.path)
    fault_point("cleaned")
    return final


def check_same_config(
    saved: Mapping[str, Any],
    current: Mapping[str, Any],
    where: str | os.PathLike[str],
    ignore: Collection[str],
) -> None:
    """Refuse to resume a checkpoint written by another config (fields in ``ignore`` may differ).

    Raises:
        ValueError: naming the checkpoint and the differing fields.
    """
    keys = (set(saved) | set(current)) - set(ignore)
    diff = sorted(k for k in keys if k not in saved or k not in current or saved[k] != current[k])
    if diff:
        raise ValueError(f"{where} was written by a different config ({', '.join(diff)}); refusing to resume")


def to_tensors(arrays: Mapping[str, NDArray[Any]]) -> dict[str, torch.Tensor]:
    """Copies of numpy arrays as tensors (for a ``weights_only`` checkpoint)."""
    return {k: torch.from_numpy(np.array(v, copy=True)) for k, v in arrays.items()}


def to_arrays(tensors: Mapping[str, torch.Tensor]) -> dict[str, NDArray[Any]]:
    """Writable numpy copies of a checkpoint's tensors."""
    return {k: v.numpy().copy() for k, v in tensors.items()}


def sim_state(sim: BatchedODG) -> dict[str, Any]:
    """:meth:`odg_env.BatchedODG.get_state` with its arrays as tensors (for a ``weights_only`` checkpoint)."""
    state = sim.get_state()
    rngs = state.pop("rngs")
    return {**{k: torch.from_numpy(v) for k, v in state.items()}, "rngs": rngs}


def restore_sim(sim: BatchedODG, checkpoint: Mapping[str, Any]) -> None:
    """Put the simulator back in the state saved in ``checkpoint["sim"]``."""
    state = dict(checkpoint["sim"])
    if "rngs" not in state:  # written before BatchedODG.get_state: generators beside, "needs_reset"
        state["rngs"] = checkpoint["env_rngs"]
        state["done"] = state.pop("needs_reset")
    sim.set_state({k: (v.numpy() if isinstance(v, torch.Tensor) else v) for k, v in state.items()})
