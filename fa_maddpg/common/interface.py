"""What the run machinery needs of a trainer: :class:`RunConfig` and :class:`Trainer`.

A trainer (the MADDPG family in :mod:`fa_maddpg`; PPO-style baselines next) keeps its own config
dataclass, learner and flat training loop, and hands the machinery a :class:`Trainer`: a record of the
few functions with which :mod:`~fa_maddpg.common.evaluation` evaluates its runs and
:mod:`~fa_maddpg.common.grid` trains, evaluates and packs a grid of them in worker processes. Nothing
here imports an algorithm; a trainer imports this layer, not the other way round.

Example (the MADDPG trainer, :data:`fa_maddpg.trainer.TRAINER`)::

    TRAINER = Trainer(
        name="fa_maddpg",
        algorithms=("fa_maddpg", "maddpg", "masked"),
        config_from_dict=TrainConfig.from_dict,
        train=train,                    # train(config, resume) -> summary dict
        load_policy=load_policy,        # load_policy(run_dir, team) -> Policy
        export_policy=export_policy,    # export_policy(run_dir) -> path of policy.npz
    )
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar

from odg_env import ODGConfig
from odg_env.eval.policy import Policy


class RunConfig(Protocol):
    """The fields of a trainer's config that the machinery reads (a frozen dataclass satisfies it)."""

    @property
    def algorithm(self) -> str:
        """Algorithm name; the grid's second directory level and the plots' line label."""
        ...

    @property
    def scenario(self) -> str:
        """The game preset (``"3v3"`` ...), the grid's first directory level."""
        ...

    @property
    def seed(self) -> int:
        """The run seed; the evaluation seed is derived from it."""
        ...

    @property
    def eval_steps(self) -> int:
        """Environment steps of the execution evaluation."""
        ...

    @property
    def out_dir(self) -> str:
        """The run directory."""
        ...

    def env_config(self, crash_mode: str | None = None) -> ODGConfig:
        """The game of the run (``crash_mode`` defaults to the training one)."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """The config as JSON-serialisable data (``config.json``, the checkpoint's ``config``)."""
        ...


C = TypeVar("C", bound=RunConfig)


@dataclass(frozen=True)
class Trainer(Generic[C]):
    """A training algorithm as the machinery drives it; module-level functions, so it pickles.

    Attributes:
        name: The trainer's name (for messages).
        algorithms: The algorithm names this trainer trains (values of ``config.algorithm``).
        config_from_dict: Rebuild (and validate) a config from ``config.to_dict()`` data.
        train: ``train(config, resume)``: train the run in ``config.out_dir`` to its end, continuing from
            its checkpoint when ``resume`` is true; returns the summary (also written as
            ``summary.json``). The same seed must give the same run, resumed or not. The machinery
            makes that crash-safe for a trainer that holds ``RunDir(out_dir).lock()`` for the run and
            writes and reads its state with :func:`~fa_maddpg.common.checkpoint.save_checkpoint` and
            :func:`~fa_maddpg.common.checkpoint.open_checkpoint` (``restore_log`` for its log).
        load_policy: ``load_policy(path, team)``: the trained agents of ``team`` (``"defender"``,
            ``"attacker"`` or ``"all"``) of a run directory as a deterministic :class:`odg_env.policy.Policy`.
        export_policy: ``export_policy(path)``: write the run's small ``policy.npz``; returns its path.
    """

    name: str
    algorithms: tuple[str, ...]
    config_from_dict: Callable[[dict[str, Any]], C]
    train: Callable[[C, bool], dict[str, Any]]
    load_policy: Callable[[str | os.PathLike[str], str], Policy]
    export_policy: Callable[[str | os.PathLike[str]], Path]
