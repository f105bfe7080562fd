"""odg-env: the crash-tolerant multi-agent offensive-defensive game of Li et al. (2023).

The main entry points:

- :func:`parallel_env` / :func:`env`: the PettingZoo Parallel and AEC APIs (``odg_v0``);
- :class:`BatchedODG`: the batched numpy core that advances ``B`` worlds per call;
- :class:`ODGConfig`: every parameter of the game, validated.

The full documentation of the game is the docstring of :mod:`odg_env.env`.
"""

# ``registration`` registers odg_env/ODG-Defense-v0 and odg_env/ODG-Attack-v0 with Gymnasium.
from odg_env import odg_v0, registration
from odg_env.config import PAIR_KINDS, PRESETS, ODGConfig
from odg_env.core import BatchedODG, StepResult
from odg_env.env import ODGParallelEnv, env, parallel_env, raw_env
from odg_env.fixed_roster import FixedRosterParallelEnv, fixed_roster
from odg_env.gym_env import ODGTeamEnv
from odg_env.policies import HeadForTargetAttackers, InterceptDefenders, RandomPolicy, ZeroPolicy, make_policy
from odg_env.rules import OUTCOMES
from odg_env.vector_env import ODGTeamVectorEnv
from odg_env.world import WorldView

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
    "registration",
]
