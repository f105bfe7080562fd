"""The run folder: what one training run writes, where, and how a grid of runs is laid out.

One run is one directory::

    config.json      the run's config (written at the start, atomically)
    log.jsonl        one JSON object per finished training episode (:mod:`~fa_maddpg.common.logs`)
    checkpoint.pt    the resumable state (:mod:`~fa_maddpg.common.checkpoint`)
    buffer.npz       a replay buffer, beside the checkpoint of an unfinished off-policy run
    summary.json     the trainer's summary, once the run is complete
    eval.json        the execution evaluation (:mod:`~fa_maddpg.common.evaluation`)
    policy.npz       a small export of the trained policy, for committing and sharing
    log.jsonl.gz     a small packed copy of the log (:func:`fa_maddpg.common.logs.pack_log`)

A grid of runs (:mod:`~fa_maddpg.common.grid`) puts each run at
``<out>/runs/<scenario>/<algorithm>/seed<k>/`` (:func:`grid_run_dir`); :func:`find_runs` reads that layout
back.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from odg_env.io import write_json_atomic

CONFIG = "config.json"
LOG = "log.jsonl"
PACKED_LOG = "log.jsonl.gz"
CHECKPOINT = "checkpoint.pt"
BUFFER = "buffer.npz"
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
    def checkpoint(self) -> Path:
        return self.path / CHECKPOINT

    @property
    def buffer(self) -> Path:
        return self.path / BUFFER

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
        """Whether there is a checkpoint to continue from."""
        return self.checkpoint.exists()

    def is_evaluated(self) -> bool:
        """Whether the run has been trained and evaluated (a grid skips it)."""
        return self.eval.exists()

    def start_fresh(self) -> None:
        """Remove what a previous run in this directory left that a new run would append to or reuse."""
        self.log.unlink(missing_ok=True)
        self.buffer.unlink(missing_ok=True)

    def write_config(self, config: dict[str, Any]) -> None:
        write_json_atomic(self.config, config, sort_keys=True)

    def read_config(self) -> dict[str, Any]:
        """The stored ``config.json`` as a dict (``FileNotFoundError`` when there is none)."""
        data = json.loads(self.config.read_text(encoding="utf-8"))
        if not isinstance(data, dict):
            raise ValueError(f"{self.config} does not hold a JSON object")
        return data

    def write_summary(self, summary: dict[str, Any]) -> None:
        write_json_atomic(self.summary, summary, sort_keys=True)


def grid_run_dir(out: str | os.PathLike[str], scenario: str, algorithm: str, seed: int) -> Path:
    """Where a grid puts the run of ``scenario``, ``algorithm`` and ``seed`` under ``out``."""
    return Path(out) / "runs" / scenario / algorithm / f"seed{seed}"


def find_runs(root: str | os.PathLike[str]) -> dict[tuple[str, str], list[Path]]:
    """``(scenario, algorithm) -> [run dirs]`` under ``root`` (a grid's ``runs`` directory)."""
    out: dict[tuple[str, str], list[Path]] = {}
    for d in sorted(Path(root).glob("*/*/seed*")):
        if d.is_dir():
            out.setdefault((d.parent.parent.name, d.parent.name), []).append(d)
    return out
