"""Running-episode accounting of a batched training loop, and the log record of a finished episode.

Every trainer on :class:`odg_env.BatchedODG` logs the same record per finished episode (``log.jsonl``):

- ``episode``: 1-based;
- ``reward``: the paper's "average reward of all normal agents in that episode", here the mean over all
  ``N`` agents of each agent's summed reward over the steps in which it was alive (a frozen agent gets no
  reward after its crash, so its pre-crash return, crash penalty included, is what it contributes; in
  ``"continue"`` mode every agent is alive throughout);
- ``defender_reward`` and ``attacker_reward``: the same mean within each team;
- ``outcome``: ``"attackers_win"``, ``"defenders_win"`` or ``"timeout"``;
- ``length`` (steps), ``crashes`` (agents frozen), ``intercepts`` (attacker-steps touching a defender, the
  collision count that ``"continue"`` mode has in place of crashes);
- ``stored``: transitions of the episode the trainer kept for learning (FA-MADDPG keeps fewer);
- ``env_steps`` and ``updates`` so far.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odg_env import OUTCOMES
from odg_env.sim.backend import Array, Backend, make_backend

#: Names of the accumulators in :meth:`EpisodeStats.state_dict` (and in a checkpoint's ``accum``).
FIELDS = ("ep_ret", "ep_len", "ep_crash", "ep_inter", "ep_store")


class EpisodeStats:
    """Accumulators of the episodes running in ``B`` worlds.

    The accumulators live on the simulator's backend: numpy by default, torch tensors on the device of a
    torch :class:`~odg_env.sim.backend.Backend` (then :meth:`add` and :meth:`reset` run there; only
    :meth:`records` and :meth:`state_dict` copy to the host, the rows of the finished worlds and the whole
    state respectively).

    Args:
        num_worlds: ``B``.
        n_agents: ``N``.
        n_defenders: Defenders, the first agents of every world.
        backend: The simulator's backend (default numpy; rewards are summed in its float dtype).
    """

    def __init__(
        self, num_worlds: int, n_agents: int, n_defenders: int, backend: Backend | None = None
    ) -> None:
        if not 0 < n_defenders < n_agents:
            raise ValueError(f"n_defenders must be in [1, n_agents), got {n_defenders} of {n_agents}")
        self.n_defenders = n_defenders
        self.backend = be = make_backend() if backend is None else backend
        xp, dev = be.xp, be.device
        self.ret = xp.zeros((num_worlds, n_agents), dtype=be.float_dtype, device=dev)  # (B, N) summed rewards
        self.length = xp.zeros((num_worlds,), dtype=xp.int64, device=dev)  # (B,)
        self.crashes = xp.zeros((num_worlds,), dtype=xp.int64, device=dev)  # (B,)
        self.intercepts = xp.zeros((num_worlds,), dtype=xp.int64, device=dev)  # (B,)
        self.stored = xp.zeros((num_worlds,), dtype=xp.int64, device=dev)  # (B,)

    def _arrays(self) -> tuple[Any, ...]:
        return (self.ret, self.length, self.crashes, self.intercepts, self.stored)

    def add(self, rewards: Array, crashed: Array, intercepted: Array, stored: Array) -> None:
        """Count one vector step: ``(B, N)`` rewards, crash and intercept flags, ``(B,)`` stored flags."""
        self.stored += stored
        self.ret += rewards
        self.length += 1
        self.crashes += crashed.sum(axis=1)
        self.intercepts += intercepted.sum(axis=1)

    def record(self, world: int, episode: int, outcome: int, env_steps: int, updates: int) -> dict[str, Any]:
        """The log record of the episode that just ended in ``world`` (see the module docstring)."""
        return self.records([world], episode, [outcome], env_steps, updates)[0]

    def records(
        self,
        worlds: Sequence[int] | NDArray[np.integer],
        first_episode: int,
        outcomes: Sequence[int] | NDArray[np.integer],
        env_steps: int,
        updates: int,
    ) -> list[dict[str, Any]]:
        """The log records of the episodes that just ended in ``worlds``, numbered from ``first_episode``.

        One host copy of those worlds' accumulators; the numbers are computed on the host, so both
        backends log the same floats for the same sums.
        """
        idx = [int(w) for w in worlds]
        host = self.backend.to_numpy
        rows = [host(a[idx]) if not self.backend.is_numpy else a[idx] for a in self._arrays()]
        ret, length, crashes, intercepts, stored = rows
        nd = self.n_defenders
        return [
            {
                "episode": first_episode + j,
                "reward": float(ret[j].mean()),
                "defender_reward": float(ret[j, :nd].mean()),
                "attacker_reward": float(ret[j, nd:].mean()),
                "outcome": OUTCOMES[int(outcomes[j])],
                "length": int(length[j]),
                "crashes": int(crashes[j]),
                "intercepts": int(intercepts[j]),
                "stored": int(stored[j]),
                "env_steps": env_steps,
                "updates": updates,
            }
            for j in range(len(idx))
        ]

    def reset(self, mask: Array) -> None:
        """Start new episodes in the ``(B,)`` masked worlds (a host or a device bool mask)."""
        be = self.backend
        if be.is_numpy:
            for a in self._arrays():
                a[mask] = 0
            return
        m = be.asarray(mask, dtype=be.xp.bool)
        self.ret.masked_fill_(m[:, None], 0.0)
        for a in self._arrays()[1:]:
            a.masked_fill_(m, 0)

    def state_dict(self) -> dict[str, NDArray[Any]]:
        """Host numpy copies of the accumulators, keyed by :data:`FIELDS`."""
        to_numpy = self.backend.to_numpy
        return {k: np.array(to_numpy(a), copy=True) for k, a in zip(FIELDS, self._arrays(), strict=True)}

    def load_state_dict(self, state: dict[str, NDArray[Any]]) -> None:
        """Restore :meth:`state_dict` (shapes must match)."""
        for k, a in zip(FIELDS, self._arrays(), strict=True):
            v = np.asarray(state[k])
            if v.shape != tuple(a.shape):
                raise ValueError(f"saved {k} has shape {v.shape}, expected {tuple(a.shape)}")
            if self.backend.is_numpy:
                a[...] = v
            else:
                a.copy_(self.backend.asarray(v, dtype=a.dtype))
