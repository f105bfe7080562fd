"""Deprecated: moved to :mod:`odg_env.envs.team`; this shim re-exports its names and will be removed."""

from odg_env._moved import warn_moved
from odg_env.envs._common import check_render_mode, opponent_seed
from odg_env.envs.team import ODGTeamEnv
from odg_env.render.renderer import RENDER_MODES

__all__ = ["RENDER_MODES", "ODGTeamEnv", "check_render_mode", "opponent_seed"]

warn_moved(__name__)
