"""Batched observations and global state.

Observation of agent ``i`` (length ``obs_dim = 4 + 2 (N - 1)``, plus ``N - 1`` with ``alive_flags``)::

    [ own position - target (2) | own velocity (2) | position - target of every other agent (2 each)
      | alive bit of every other agent (1 each, only with alive_flags) ]

The other agents come in a fixed order: teammates in index order (skipping ``i``), then opponents in
index order. A frozen (crashed) agent's relative position is replaced by the sentinel, ``(-1, -1)`` by
default: the paper's frozen-agent observation convention.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def observation_order(n_defenders: int, n_attackers: int) -> NDArray[np.intp]:
    """``(N, N - 1)`` global indices of the other agents in agent ``i``'s observation."""
    defenders = list(range(n_defenders))
    attackers = list(range(n_defenders, n_defenders + n_attackers))
    rows = []
    for i in defenders + attackers:
        mates, foes = (defenders, attackers) if i < n_defenders else (attackers, defenders)
        rows.append([j for j in mates if j != i] + foes)
    return np.asarray(rows, dtype=np.intp).reshape(n_defenders + n_attackers, -1)


def observe(
    pos: NDArray[np.float64],
    vel: NDArray[np.float64],
    alive: NDArray[np.bool_],
    target: NDArray[np.float64],
    order: NDArray[np.intp],
    sentinel: NDArray[np.float64],
    alive_flags: bool,
) -> NDArray[np.float32]:
    """Observations of every agent of every world.

    Args:
        pos, vel: ``(B, N, 2)``.
        alive: ``(B, N)``.
        target: ``(B, 2)``.
        order: ``(N, N - 1)`` from :func:`observation_order`.
        sentinel: ``(2,)`` value for a frozen agent's relative position.

    Returns:
        ``(B, N, obs_dim)`` float32.
    """
    b, n = alive.shape
    rel = pos - target[:, None, :]
    others_alive = alive[:, order]  # (B, N, N-1)
    others = np.where(others_alive[..., None], rel[:, order], sentinel)  # (B, N, N-1, 2)
    parts = [rel, vel, others.reshape(b, n, -1)]
    if alive_flags:
        parts.append(others_alive)
    return np.concatenate(parts, axis=2, dtype=np.float32)


def global_state(
    pos: NDArray[np.float64],
    vel: NDArray[np.float64],
    alive: NDArray[np.bool_],
    target: NDArray[np.float64],
) -> NDArray[np.float32]:
    """``(B, 5 N + 2)``: ``(x, y, vx, vy, alive)`` of every agent in global order, then the target ``(x, y)``.

    Positions are absolute (not relative to the target); frozen agents keep their true frozen position.
    """
    b = alive.shape[0]
    per_agent = np.concatenate([pos, vel, alive[..., None]], axis=2, dtype=np.float32)
    return np.concatenate([per_agent.reshape(b, -1), target], axis=1, dtype=np.float32)
