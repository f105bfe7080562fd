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

from typing import Any

import numpy as np
from numpy.typing import NDArray

from odg_env import OUTCOMES

#: Names of the accumulators in :meth:`EpisodeStats.state_dict` (and in a checkpoint's ``accum``).
FIELDS = ("ep_ret", "ep_len", "ep_crash", "ep_inter", "ep_store")


class EpisodeStats:
    """Accumulators of the episodes running in ``B`` worlds.

    Args:
        num_worlds: ``B``.
        n_agents: ``N``.
        n_defenders: Defenders, the first agents of every world.
    """

    def __init__(self, num_worlds: int, n_agents: int, n_defenders: int) -> None:
        if not 0 < n_defenders < n_agents:
            raise ValueError(f"n_defenders must be in [1, n_agents), got {n_defenders} of {n_agents}")
        self.n_defenders = n_defenders
        self.ret = np.zeros((num_worlds, n_agents))  # (B, N) summed rewards
        self.length = np.zeros(num_worlds, dtype=np.int64)  # (B,)
        self.crashes = np.zeros(num_worlds, dtype=np.int64)  # (B,)
        self.intercepts = np.zeros(num_worlds, dtype=np.int64)  # (B,)
        self.stored = np.zeros(num_worlds, dtype=np.int64)  # (B,)

    def add(
        self,
        rewards: NDArray[np.float64],
        crashed: NDArray[np.bool_],
        intercepted: NDArray[np.bool_],
        stored: NDArray[np.bool_],
    ) -> None:
        """Count one vector step: ``(B, N)`` rewards, crash and intercept flags, ``(B,)`` stored flags."""
        self.stored += stored
        self.ret += rewards
        self.length += 1
        self.crashes += crashed.sum(axis=1)
        self.intercepts += intercepted.sum(axis=1)

    def record(self, world: int, episode: int, outcome: int, env_steps: int, updates: int) -> dict[str, Any]:
        """The log record of the episode that just ended in ``world`` (see the module docstring)."""
        nd = self.n_defenders
        return {
            "episode": episode,
            "reward": float(self.ret[world].mean()),
            "defender_reward": float(self.ret[world, :nd].mean()),
            "attacker_reward": float(self.ret[world, nd:].mean()),
            "outcome": OUTCOMES[outcome],
            "length": int(self.length[world]),
            "crashes": int(self.crashes[world]),
            "intercepts": int(self.intercepts[world]),
            "stored": int(self.stored[world]),
            "env_steps": env_steps,
            "updates": updates,
        }

    def reset(self, mask: NDArray[np.bool_]) -> None:
        """Start new episodes in the ``(B,)`` masked worlds."""
        self.ret[mask] = 0.0
        self.length[mask] = 0
        self.crashes[mask] = 0
        self.intercepts[mask] = 0
        self.stored[mask] = 0

    def state_dict(self) -> dict[str, NDArray[Any]]:
        """Copies of the accumulators, keyed by :data:`FIELDS`."""
        arrays = (self.ret, self.length, self.crashes, self.intercepts, self.stored)
        return {k: a.copy() for k, a in zip(FIELDS, arrays, strict=True)}

    def load_state_dict(self, state: dict[str, NDArray[Any]]) -> None:
        """Restore :meth:`state_dict` (shapes must match)."""
        for k, a in zip(
            FIELDS, (self.ret, self.length, self.crashes, self.intercepts, self.stored), strict=True
        ):
            v = np.asarray(state[k])
            if v.shape != a.shape:
                raise ValueError(f"saved {k} has shape {v.shape}, expected {a.shape}")
            a[...] = v
