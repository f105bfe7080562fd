"""Deprecated: moved to :mod:`odg_env.sim.spawn`; this shim re-exports its public names and will be removed."""

from odg_env._moved import warn_moved
from odg_env.sim.spawn import CANDIDATES, MAX_BLOCKS, spawn

__all__ = ["CANDIDATES", "MAX_BLOCKS", "spawn"]

warn_moved(__name__)
