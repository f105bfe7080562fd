"""Deprecated: moved to :mod:`odg_env.envs.registration`.

This shim re-exports its names and will be removed.
"""

from odg_env._moved import warn_moved
from odg_env.envs.registration import ENV_IDS, register_envs

__all__ = ["ENV_IDS", "register_envs"]

warn_moved(__name__)
