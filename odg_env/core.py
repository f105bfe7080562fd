"""Deprecated: moved into :mod:`odg_env.sim`; this shim re-exports its public names and will be removed."""

from odg_env._moved import warn_moved
from odg_env.sim.batched import BatchedODG, estimate_memory
from odg_env.sim.state import StepResult

__all__ = ["BatchedODG", "StepResult", "estimate_memory"]

warn_moved(__name__)
