"""The MADDPG family as a :class:`~fa_maddpg.common.interface.Trainer` of the shared machinery.

:data:`TRAINER` is what :mod:`fa_maddpg.common.grid` and :mod:`fa_maddpg.common.evaluation` drive:
:class:`~fa_maddpg.config.TrainConfig`, :func:`~fa_maddpg.train.train`,
:func:`~fa_maddpg.policy.load_policy` and :func:`~fa_maddpg.policy.export_policy`.
:func:`evaluate_run` is the execution evaluation of one of its runs (``fa-maddpg evaluate``).
"""

from __future__ import annotations

import os
from typing import Any

from fa_maddpg.common import evaluation
from fa_maddpg.common.interface import Trainer
from fa_maddpg.config import ALGORITHMS, TrainConfig
from fa_maddpg.policy import export_policy, load_policy
from fa_maddpg.train import train

TRAINER: Trainer[TrainConfig] = Trainer(
    name="fa_maddpg",
    algorithms=ALGORITHMS,
    config_from_dict=TrainConfig.from_dict,
    train=train,
    load_policy=load_policy,
    export_policy=export_policy,
)


def evaluate_run(
    run_dir: str | os.PathLike[str],
    steps: int | None = None,
    seed: int | None = None,
    crash_mode: str = "freeze",
    write: bool = True,
) -> dict[str, Any]:
    """Evaluate a trained run directory (Section 4.2.2); by default write ``eval.json`` beside it.

    Args:
        run_dir: Directory with ``checkpoint.pt``.
        steps: Step budget; ``None`` uses the run's ``eval_steps`` (50,000).
        seed: Evaluation seed; ``None`` uses ``10_000 + config.seed``.
        crash_mode: ``"freeze"`` (the paper's execution protocol) or ``"continue"``.
        write: Write ``eval.json`` (atomically).
    """
    return evaluation.evaluate_run(
        run_dir, TRAINER, steps=steps, seed=seed, crash_mode=crash_mode, write=write
    )
