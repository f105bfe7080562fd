"""The simulator: the game's state, its one set of rules as pure kernels, and the batched shell.

- :mod:`~odg_env.sim.state`: :class:`State`, :class:`Params` (the config's derived constants),
  :class:`StepResult`, :class:`Events`, the outcome codes;
- :mod:`~odg_env.sim.kernels`: dynamics, contacts, crashes, rewards, episode end;
- :mod:`~odg_env.sim.observations`: observations and the global state;
- :mod:`~odg_env.sim.spawn`: the initial placement and the per-world random streams;
- :mod:`~odg_env.sim.backend`: numpy or torch under one array-API source;
- :mod:`~odg_env.sim.batched`: :class:`BatchedODG`, the stateful shell;
- :mod:`~odg_env.sim.sharded`: :class:`ShardedODG`, one batch in shards, one per core (this process and
  worker processes);
- :mod:`~odg_env.sim.world`: :class:`WorldView`, a read-only snapshot of one world.
"""

from odg_env.sim.backend import BACKENDS, Backend, make_backend
from odg_env.sim.batched import BatchedODG, estimate_memory
from odg_env.sim.sharded import ShardedODG
from odg_env.sim.state import (
    ATTACKER,
    ATTACKERS_WIN,
    DEFENDER,
    DEFENDERS_WIN,
    OUTCOMES,
    RUNNING,
    TIMEOUT,
    Events,
    Params,
    State,
    StepResult,
    observation_order,
)
from odg_env.sim.world import WorldView

__all__ = [
    "ATTACKER",
    "ATTACKERS_WIN",
    "BACKENDS",
    "DEFENDER",
    "DEFENDERS_WIN",
    "OUTCOMES",
    "RUNNING",
    "TIMEOUT",
    "Backend",
    "BatchedODG",
    "Events",
    "Params",
    "ShardedODG",
    "State",
    "StepResult",
    "WorldView",
    "estimate_memory",
    "make_backend",
    "observation_order",
]
