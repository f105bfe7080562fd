"""Batched observations and global state.

Observation of agent ``i`` (length ``obs_dim = 4 + 2 (N - 1)``, plus ``N - 1`` with ``alive_flags``)::

    [ own position - target (2) | own velocity (2) | position - target of every other agent (2 each)
      | alive bit of every other agent (1 each, only with alive_flags) ]

The other agents come in a fixed order: teammates in index order (skipping ``i``), then opponents in
index order. A frozen (crashed) agent's relative position is replaced by the sentinel, ``(-1, -1)`` by
default: the paper's frozen-agent observation convention.

:func:`observe` is the plain form (the observations of arbitrary ``(B, N, 2)`` states, used by tests and
by the dense reference step of ``tests/dense_kernels.py``); the simulator runs
:class:`ObservationPlan`, bitwise equal to it (``tests/test_kernels.py`` checks the equality).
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
    or sentinel) are cast to float32 into one source row per world, then a single fancy index picks
    each agent's observation out of it. Each ``(x, y)`` float32 pair moves as one 8-byte word, which
    halves the gather.

    Args:
        order: ``(N, N - 1)`` from :func:`observation_order`.
        sentinel: ``(2,)`` value for a frozen agent's relative position.
        alive_flags: whether observations end with the other agents' alive bits.
    """

    def __init__(self, order: NDArray[np.intp], sentinel: NDArray[np.float64], alive_flags: bool) -> None:
        n = order.shape[0]
        self.n_agents = n
        self.order = order
        self.alive_flags = alive_flags
        self.sentinel = np.asarray(sentinel, dtype=np.float64).astype(np.float32).view(np.int64)[0]
        # Source words per world: rel (N) | vel (N) | rel or sentinel (N).
        own = np.arange(n)[:, None]
        self.columns = np.concatenate([own, n + own, 2 * n + order], axis=1).reshape(-1).astype(np.intp)
        self.obs_dim = 4 + 2 * (n - 1) + ((n - 1) if alive_flags else 0)

    def __call__(
        self, rel: NDArray[np.float64], vel: NDArray[np.float64], alive: NDArray[np.bool_]
    ) -> NDArray[np.float32]:
        """Observations (bitwise equal to :func:`observe`) from positions relative to the target.

        Args:
            rel: ``(B, N, 2)`` positions minus the world's target (any memory layout).
            vel: ``(B, N, 2)`` (any memory layout).
            alive: ``(B, N)``.

        Returns:
            A new ``(B, N, obs_dim)`` float32 array.
        """
        b, n = alive.shape
        words = np.empty((b, 3, n), dtype=np.int64)
        pairs = words.view(np.float32).reshape(b, 3, n, 2)
        pairs[:, 0] = rel
        pairs[:, 1] = vel
        words[:, 2] = words[:, 0]
        np.copyto(words[:, 2], self.sentinel, where=~alive)
        # np.take returns C order (unlike [:, cols]); mode="clip" skips the bounds checks.
        gathered = np.take(words.reshape(b, 3 * n), self.columns, axis=1, mode="clip")
        main = gathered.view(np.float32).reshape(b, n, 2 * n + 2)
        if not self.alive_flags:
            return main
        flags = alive[:, self.order]  # (B, N, N - 1)
        return np.concatenate((main, flags), axis=2, dtype=np.float32)
