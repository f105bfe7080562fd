"""An example league submission: a tiny heuristic attacker team, given as ``module:attr``.

Every attacker heads for the target, but sidesteps: its goal is the target pushed away from the nearest
live defender, so it curls around the defence instead of running into it. Built on the documented
helpers of :mod:`odg_env.eval.scripted` (:class:`~odg_env.eval.scripted.TeamPolicyBase`,
:class:`~odg_env.eval.scripted.TeamView`).

Submit it with::

    odg-env league submit dodger --path examples --attacker league_submission_attacker:policy
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig
from odg_env.eval.scripted import TeamPolicyBase

#: How far (in canvas units) the goal is moved away from the nearest defender.
SIDESTEP = 0.3


class DodgeAttackers(TeamPolicyBase):
    """Head for the target, offset away from the nearest live defender."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        v = self.parse(obs)
        gap = v.pos[:, :, None, :] - v.foes  # (B, n, m, 2): from each defender to me
        dist = np.where(v.foes_alive, np.linalg.norm(gap, axis=-1), np.inf)
        k = dist.argmin(axis=-1)
        away = np.take_along_axis(gap, k[..., None, None], axis=2)[:, :, 0]
        d = np.take_along_axis(dist, k[..., None], axis=2)
        unit = np.where(np.isfinite(d), away / np.maximum(d, 1e-9), 0.0)
        # close to the target, go straight in
        near = np.linalg.norm(v.pos, axis=-1, keepdims=True) < 2 * SIDESTEP
        goal = np.where(near, 0.0, SIDESTEP * unit)
        return self.steer(v, goal)


def policy(config: ODGConfig, team: str) -> DodgeAttackers:
    """The factory ``(config, team) -> policy`` that ``module:attr`` specs call."""
    if team != "attacker":
        raise ValueError(f"this example plays only the attackers, asked for the {team}s")
    return DodgeAttackers(config, "attacker")
