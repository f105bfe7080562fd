"""Deprecated: moved into :mod:`odg_env.sim`; this shim re-exports its public names and will be removed."""

from odg_env._moved import warn_moved
from odg_env.sim.state import observation_order

__all__ = ["observation_order"]

warn_moved(__name__)
