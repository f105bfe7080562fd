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


# ---------------------------------------------------------------------------------------- fast path
class ObservationPlan:
    """One gather that builds every observation, precomputed for a layout.

    :func:`observe` in two moves: the per-agent pieces (relative position, velocity, relative position
    or sentinel, alive bit) are cast to float32 into one ``(B, S)`` source row per world, then a single
    fancy index picks each agent's observation out of it.

    Args:
        order: ``(N, N - 1)`` from :func:`observation_order`.
        sentinel: ``(2,)`` value for a frozen agent's relative position.
        alive_flags: whether observations end with the other agents' alive bits.
    """

    def __init__(self, order: NDArray[np.intp], sentinel: NDArray[np.float64], alive_flags: bool) -> None:
        n = order.shape[0]
        self.n_agents = n
        self.alive_flags = alive_flags
        self.sentinel = np.asarray(sentinel, dtype=np.float64).astype(np.float32)
        self.width = 7 * n if alive_flags else 6 * n  # rel | vel | rel or sentinel | alive
        others = np.stack([4 * n + 2 * order, 4 * n + 2 * order + 1], axis=2).reshape(n, -1)
        own = np.arange(n)[:, None]
        parts = [2 * own, 2 * own + 1, 2 * n + 2 * own, 2 * n + 2 * own + 1, others]
        if alive_flags:
            parts.append(6 * n + order)
        self.columns = np.concatenate(parts, axis=1).reshape(-1).astype(np.intp)
        self.obs_dim = self.columns.size // n

    def __call__(
        self, rel: NDArray[np.float64], vel: NDArray[np.float64], alive: NDArray[np.bool_]
    ) -> NDArray[np.float32]:
        """Observations (bitwise equal to :func:`observe`) from positions relative to the target.

        Args:
            rel: ``(B, N, 2)`` positions minus the world's target.
            vel: ``(B, N, 2)``.
            alive: ``(B, N)``.

        Returns:
            A new ``(B, N, obs_dim)`` float32 array.
        """
        b, n = alive.shape
        src = np.empty((b, self.width), dtype=np.float32)
        src[:, : 2 * n] = rel.reshape(b, 2 * n)
        src[:, 2 * n : 4 * n] = vel.reshape(b, 2 * n)
        masked = src[:, 4 * n : 6 * n]
        masked[...] = src[:, : 2 * n]
        np.copyto(masked.reshape(b, n, 2), self.sentinel, where=~alive[:, :, None])
        if self.alive_flags:
            src[:, 6 * n :] = alive
        return src[:, self.columns].reshape(b, n, self.obs_dim)
