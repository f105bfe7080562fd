"""Atomic files and checkpoints.

Every file a run writes goes to a temporary file in the same directory first and is then moved into
place with ``os.replace``, so an interrupted run never leaves a half-written checkpoint, log or result.

A checkpoint (``checkpoint.pt``, ``torch.save`` of a dict of tensors, numbers, strings and dicts, so that
``torch.load(..., weights_only=True)`` reads it) holds: ``config`` (the :class:`TrainConfig` dict),
``learner`` (actors, critics, their targets and both Adam optimisers), ``episode``, ``env_steps``,
``updates``, ``next_update_at``, the RNG states (``torch_rng``; ``rng``, the learner's numpy generator;
``env_rngs``, one per world), the simulator state and the per-world episode accumulators, and
``complete``. While a run is in progress its replay buffer is saved beside it as ``buffer.npz`` (needed
to resume to the same result); the final checkpoint of a finished run drops the buffer.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from odg_env.io import atomic_path, write_json_atomic, write_text_atomic

CHECKPOINT = "checkpoint.pt"
BUFFER = "buffer.npz"
FORMAT = 1


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    write_text_atomic(path, text)


def atomic_write_json(path: str | os.PathLike[str], data: Any) -> None:
    write_json_atomic(path, data, sort_keys=True)


def atomic_torch_save(path: str | os.PathLike[str], obj: Any) -> None:
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


def atomic_savez(path: str | os.PathLike[str], arrays: dict[str, Any]) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)


def load_checkpoint(path: str | os.PathLike[str], map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a checkpoint (``weights_only=True``) and check its format."""
    p = Path(path)
    if p.is_dir():
        p = p / CHECKPOINT
    if not p.is_file():
        raise FileNotFoundError(f"no checkpoint at {p}")
    data = torch.load(p, map_location=map_location, weights_only=True)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{p} is not an fa_maddpg checkpoint of format {FORMAT}")
    return data


def load_buffer(path: str | os.PathLike[str]) -> dict[str, Any]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
