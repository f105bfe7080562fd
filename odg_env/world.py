"""Deprecated: moved into :mod:`odg_env.sim`; this shim re-exports its public names and will be removed."""

from odg_env._moved import warn_moved
from odg_env.sim.world import WorldView

__all__ = ["WorldView"]

warn_moved(__name__)
