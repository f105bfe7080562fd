"""Observations and the global state, as array-API kernels of a :class:`~odg_env.sim.state.State`.

Observation of agent ``i`` (length ``obs_dim = 4 + 2 (N - 1)``, plus ``N - 1`` with ``alive_flags``)::

    [ own position - target (2) | own velocity (2) | position - target of every other agent (2 each)
      | alive bit of every other agent (1 each, only with alive_flags) ]

The other agents come in a fixed order (:func:`~odg_env.sim.state.observation_order`): teammates in
index order (skipping ``i``), then opponents in index order. A frozen (crashed) agent's relative
position is replaced by the sentinel, ``(-1, -1)`` by default: the paper's frozen-agent convention.
"""

from __future__ import annotations

from odg_env.sim.backend import Array, world_last
from odg_env.sim.state import Params, State


def observe(p: Params, s: State) -> Array:
    """``(B, N, obs_dim)`` float32 observations of every agent of every world of ``s``."""
    xp = p.backend.xp
    pos, target = world_last(xp, s.pos), world_last(xp, s.target)
    return observation_rows(
        p, pos - target[:, None, :], world_last(xp, s.vel), world_last(xp, s.alive), s.alive
    )


def observation_rows(p: Params, rel: Array, vel: Array, alive: Array, alive_rows: Array) -> Array:
    """:func:`observe` of world-last pieces: ``(2, N, B)`` positions relative to the target and
    velocities, ``(N, B)`` alive flags (and the same ``(B, N)``, ``alive_rows``, for the alive bits).

    Built by one gather: each world's pieces (relative positions, velocities, and relative positions
    with the sentinel for frozen agents, ``3 N`` in all) are laid out world-major as ``(B, 3 N, 2)``
    float32 (x and y interleaved: two transposing, casting copies of ``O(N)`` values a world), and
    ``Params.obs_columns`` picks every agent's observation out of each world's row of pairs.
    """
    xp = p.backend.xp
    n, b = alive.shape
    seen = xp.where(alive, rel, p.sentinel)  # others see frozen agents so
    planes = xp.concat([rel, vel, seen], axis=1)  # (2, 3 N, B), the state's float dtype
    pieces = xp.empty((b, 3 * n, 2), dtype=xp.float32, device=p.backend.device)
    pieces[:, :, 0] = planes[0].T  # (one transposing copy per plane: numpy is slow to interleave pairs)
    pieces[:, :, 1] = planes[1].T
    obs = p.backend.take_pairs(pieces, p.obs_columns)  # (B, N (N + 1), 2)
    obs = xp.reshape(obs, (b, n, 2 * n + 2))
    if not p.config.alive_flags:
        return obs
    flags = xp.reshape(xp.take(alive_rows, p.obs_order, axis=1), (b, n, n - 1))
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
