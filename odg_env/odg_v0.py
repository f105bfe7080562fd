"""Versioned entry points of the ODG, PettingZoo style: ``from odg_env import odg_v0``."""

from odg_env.envs.parallel import ODGParallelEnv, env, parallel_env, raw_env

__all__ = ["ODGParallelEnv", "env", "parallel_env", "raw_env"]
