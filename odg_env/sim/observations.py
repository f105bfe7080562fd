"""Observations and the global state, as array-API kernels of a :class:`~odg_env.sim.state.State`.

Observation of agent ``i`` (length ``obs_dim = 4 + 2 (N - 1)``, plus ``N - 1`` with ``alive_flags``)::

    [ own position - target (2) | own velocity (2) | position - target of every other agent (2 each)
      | alive bit of every other agent (1 each, only with alive_flags) ]

The other agents come in a fixed order (:func:`~odg_env.sim.state.observation_order`): teammates in
index order (skipping ``i``), then opponents in index order. A frozen (crashed) agent's relative
position is replaced by the sentinel, ``(-1, -1)`` by default: the paper's frozen-agent convention.
"""

from __future__ import annotations

from odg_env.sim.backend import Array
from odg_env.sim.state import Params, State


def observe(p: Params, s: State) -> Array:
    """``(B, N, obs_dim)`` float32 observations of every agent of every world of ``s``.

    Built by one gather: each world's pieces (relative positions, velocities, relative positions with
    the sentinel for frozen agents) are stacked into ``(B, 3 N, 2)`` rows, and ``Params.obs_columns``
    picks every agent's observation out of them.
    """
    xp = p.backend.xp
    b, n = s.alive.shape
    rel = xp.astype(s.pos - s.target[:, None, :], xp.float32)
    seen = xp.where(s.alive[..., None], rel, p.sentinel)  # others see frozen agents as the sentinel
    pieces = xp.concat([rel, xp.astype(s.vel, xp.float32), seen], axis=1)  # (B, 3 N, 2)
    obs = xp.reshape(xp.take(pieces, p.obs_columns, axis=1), (b, n, 2 * n + 2))
    if not p.config.alive_flags:
        return obs
    flags = xp.reshape(xp.take(s.alive, p.obs_order, axis=1), (b, n, n - 1))
    return xp.concat([obs, xp.astype(flags, xp.float32)], axis=2)


def global_state(p: Params, s: State) -> Array:
    """``(B, 5 N + 2)`` float32: ``(x, y, vx, vy, alive)`` of every agent in global order, then the target.

    Positions are absolute (not relative to the target); frozen agents keep their frozen position.
    """
    xp = p.backend.xp
    b = s.alive.shape[0]
    alive = xp.astype(s.alive, p.backend.float_dtype)[..., None]
    per_agent = xp.reshape(xp.concat([s.pos, s.vel, alive], axis=2), (b, -1))
    return xp.astype(xp.concat([per_agent, s.target], axis=1), xp.float32)
