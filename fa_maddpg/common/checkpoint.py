"""Atomic files and checkpoints, the part that does not depend on the algorithm.

Every file a run writes goes to a temporary file in the same directory first and is then moved into
place with ``os.replace`` (:mod:`odg_env.io`), so an interrupted run never leaves a half-written
checkpoint, log or result.

A checkpoint (``checkpoint.pt``) is ``torch.save`` of a dict of tensors, numbers, strings, lists and dicts
only, so that ``torch.load(..., weights_only=True)`` reads it without unpickling code. Every checkpoint has
these keys (format :data:`FORMAT`); a trainer adds its own (for the MADDPG trainer see
:mod:`fa_maddpg.train`):

==============  =============================================================================
``format``      :data:`FORMAT`
``config``      the run's config as a dict (``config.to_dict()``)
``episode``     training episodes finished
``complete``    whether the run has reached its episode budget
``summary``     the trainer's summary of a complete run (``{}`` before)
``sim``         the simulator state, :func:`sim_state` (arrays as tensors, each world's generator)
``accum``       per-world loop state (the running episodes' accumulators, :mod:`.episodes`)
==============  =============================================================================

Arrays too large for the checkpoint (a replay buffer) are saved beside it as ``.npz``
(:func:`save_checkpoint` writes them first, so a checkpoint never points at a missing buffer).
"""

from __future__ import annotations

import os
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fa_maddpg.common.run_dir import CHECKPOINT, RunDir
from odg_env import BatchedODG
from odg_env._extras import raise_missing_extra
from odg_env.io import atomic_path, write_json_atomic, write_text_atomic

try:  # the train extra
    import torch
except ModuleNotFoundError as err:
    raise_missing_extra(err, "train", "fa_maddpg")

FORMAT = 1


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
    """The arrays of an ``.npz`` file (no pickles)."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def load_checkpoint(path: str | os.PathLike[str], map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint (``weights_only=True``) and check its format.

    Args:
        path: A run directory or its ``checkpoint.pt``.
        map_location: Where the tensors go.

    Raises:
        FileNotFoundError: if there is no checkpoint.
        ValueError: if the file is not a checkpoint of format :data:`FORMAT`.
    """
    p = Path(path)
    if p.is_dir():
        p = p / CHECKPOINT
    if not p.is_file():
        raise FileNotFoundError(f"no checkpoint at {p}")
    data = torch.load(p, map_location=map_location, weights_only=True)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{p} is not an fa_maddpg checkpoint of format {FORMAT}")
    return data


def save_checkpoint(run: RunDir, state: dict[str, Any], arrays: Mapping[str, Any] | None = None) -> None:
    """Write ``state`` (format key added) as ``run.checkpoint``; ``arrays`` as ``run.buffer`` first.

    Without ``arrays`` (a finished run) a buffer left by an earlier checkpoint is removed afterwards.
    """
    if arrays is not None:
        atomic_savez(run.buffer, arrays)  # first: the checkpoint needs it
    atomic_torch_save(run.checkpoint, {"format": FORMAT, **state})
    if arrays is None:
        run.buffer.unlink(missing_ok=True)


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
