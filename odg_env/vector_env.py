"""Deprecated: moved to :mod:`odg_env.envs.team_vector`.

This shim re-exports its names and will be removed.
"""

from odg_env._moved import warn_moved
from odg_env.envs.team_vector import ODGTeamVectorEnv

__all__ = ["ODGTeamVectorEnv"]

warn_moved(__name__)
