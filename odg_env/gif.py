"""Deprecated: moved to :mod:`odg_env.render.gif`; this shim re-exports its names and will be removed."""

from odg_env._moved import warn_moved
from odg_env.render.gif import record_episode, save_episode_gif

__all__ = ["record_episode", "save_episode_gif"]

warn_moved(__name__)
