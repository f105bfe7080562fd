"""Deprecated: moved into :mod:`odg_env.sim`; this shim re-exports its public names and will be removed."""

from odg_env._moved import warn_moved
from odg_env.sim.state import ATTACKERS_WIN, DEFENDERS_WIN, OUTCOMES, RUNNING, TIMEOUT, Events

__all__ = ["ATTACKERS_WIN", "DEFENDERS_WIN", "OUTCOMES", "RUNNING", "TIMEOUT", "Events"]

warn_moved(__name__)
