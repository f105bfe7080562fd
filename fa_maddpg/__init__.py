"""FA-MADDPG (Li et al. 2023), the MADDPG baseline and a masked variant for the ODG game.

Every agent of both teams has its own actor (its observation -> a 2-D force through ``tanh``) and its
own centralized critic over all agents' observations and actions, opponents included; target networks
with soft updates; centralized training, decentralized execution. The three algorithms differ only in
the crash mode they train in and in what they store (:mod:`fa_maddpg.buffer`):

| algorithm   | trains in    | replay buffer                                                         |
|-------------|--------------|-----------------------------------------------------------------------|
| `fa_maddpg` | `"freeze"`   | only each episode's transitions up to its first crash (Algorithm 1)   |
| `maddpg`    | `"continue"` | everything (the paper's "agents still run normally after a collision") |
| `masked`    | `"freeze"`   | everything, frozen agents as a sentinel input, their losses masked    |

All three are evaluated the same way, in ``"freeze"`` (:mod:`fa_maddpg.common.evaluation`).

Decisions the paper leaves open (each documented where it is made):

- episode length: the game's ``max_cycles=25`` (MPE); exploration: Gaussian noise, sigma 0.1, on the
  ``tanh`` action, clipped to ``[-1, 1]``;
- from the original MADDPG code: updates start once the buffer holds ``batch_size * max_cycles``
  transitions, one update after every 100 *environment steps* (the paper says "samples added to the
  buffer", which for FA-MADDPG would be fewer), gradients clipped to norm 0.5 per weight tensor, uniform
  sampling with replacement; unlike that code, targets start as copies of the online networks, all
  agents are updated simultaneously on one shared minibatch, and the actor regulariser is off by
  default (``actor_reg=1e-3`` restores it);
- FA-MADDPG's crash transition is kept with every agent done (``strict_crash_transition=True`` drops
  it); timeouts are truncations and bootstrap;
- the "average reward of all normal agents" is the mean over all agents of each agent's summed reward
  over the steps in which it was alive.

Modules. The algorithm: :mod:`~fa_maddpg.config` (``TrainConfig``), :mod:`~fa_maddpg.networks`
(stacked per-agent MLPs), :mod:`~fa_maddpg.buffer` (replay buffer and storage rules),
:mod:`~fa_maddpg.maddpg` (batched updates), :mod:`~fa_maddpg.train` (the training loop),
:mod:`~fa_maddpg.policy` (trained actors as team policies) and :mod:`~fa_maddpg.trainer` (the algorithm
as a ``Trainer`` of the shared machinery, and ``evaluate_run``). The paper's experiment:
:mod:`~fa_maddpg.reproduce` and :mod:`~fa_maddpg.cli` (``fa-maddpg train | evaluate | reproduce |
plot``). The training machinery that does not depend on the algorithm (run folder, checkpoints, logs,
seeding, evaluation of a run, plots, the grid of runs) is :mod:`fa_maddpg.common`, for every trainer of
the project; importing it does not import the algorithm (the names below are loaded on first use).

Example:
    >>> from fa_maddpg import TrainConfig, train
    >>> cfg = TrainConfig(algorithm="fa_maddpg", scenario="3v3", episodes=8000, out_dir="runs/fa")
    >>> summary = train(cfg)  # doctest: +SKIP
"""

from __future__ import annotations

import sys
from importlib import import_module
from types import ModuleType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fa_maddpg.config import ALGORITHMS, TrainConfig
    from fa_maddpg.train import train

__all__ = ["ALGORITHMS", "TrainConfig", "train"]

_LAZY = {"ALGORITHMS": "fa_maddpg.config", "TrainConfig": "fa_maddpg.config", "train": "fa_maddpg.train"}


def __getattr__(name: str) -> Any:
    """Load the public names on first use, so that ``fa_maddpg.common`` imports without the algorithm."""
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'fa_maddpg' has no attribute {name!r}")


class _Package(ModuleType):
    def __setattr__(self, name: str, value: Any) -> None:
        # Importing the submodule fa_maddpg.train binds it as the package attribute ``train``; the
        # package's ``train`` is the function (``from fa_maddpg import train``), so bind that instead.
        if name == "train" and isinstance(value, ModuleType):
            value = value.train
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
