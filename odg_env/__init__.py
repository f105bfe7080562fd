"""odg-env: the crash-tolerant multi-agent offensive-defensive game of Li et al. (2023).

The main entry points:

- :func:`parallel_env` / :func:`env`: the PettingZoo Parallel and AEC APIs (``odg_v0``);
- :class:`BatchedODG`: the batched numpy core that advances ``B`` worlds per call;
- :class:`ODGConfig`: every parameter of the game, validated.

The package is layered: :mod:`odg_env.envs` (the PettingZoo and Gymnasium shells), :mod:`odg_env.eval`
(policies, statistics, leaderboard) and :mod:`odg_env.render` (pictures and GIFs) around the simulator.
The full documentation of the game is the module docstring of :mod:`odg_env.envs.parallel`
(``python -m pydoc odg_env.envs.parallel``), also carried by ``help(odg_env.env)``.
"""

from typing import Any

from odg_env import odg_v0
from odg_env._moved import MOVED, import_moved
from odg_env.config import PAIR_KINDS, PRESETS, ODGConfig
from odg_env.envs import registration as _registration  # noqa: F401  (registers the Gymnasium ids)
from odg_env.envs.fixed_roster import FixedRosterParallelEnv, fixed_roster
from odg_env.envs.parallel import ODGParallelEnv, env, parallel_env, raw_env
from odg_env.envs.team import ODGTeamEnv
from odg_env.envs.team_vector import ODGTeamVectorEnv
from odg_env.eval.scripted import (
    HeadForTargetAttackers,
    InterceptDefenders,
    RandomPolicy,
    ZeroPolicy,
    make_policy,
)
from odg_env.sim import BatchedODG, StepResult, WorldView
from odg_env.sim.state import OUTCOMES

__version__ = "0.1.0"

__all__ = [
    "OUTCOMES",
    "PAIR_KINDS",
    "PRESETS",
    "BatchedODG",
    "FixedRosterParallelEnv",
    "HeadForTargetAttackers",
    "InterceptDefenders",
    "ODGConfig",
    "ODGParallelEnv",
    "ODGTeamEnv",
    "ODGTeamVectorEnv",
    "RandomPolicy",
    "StepResult",
    "WorldView",
    "ZeroPolicy",
    "__version__",
    "env",
    "fixed_roster",
    "make_policy",
    "odg_v0",
    "parallel_env",
    "raw_env",
]


def __getattr__(name: str) -> Any:
    # The moved modules were attributes of the package once it was imported; their shims still are.
    if name in MOVED:
        return import_moved(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
