"""An example league submission: a tiny heuristic defender team, given as ``module:attr``.

Every defender guards the target: it heads for the point a third of the way from the target to the
nearest live attacker, so it stands between them. Built on the documented helpers of
:mod:`odg_env.eval.scripted` (:class:`~odg_env.eval.scripted.TeamPolicyBase` parses the observations into
a :class:`~odg_env.eval.scripted.TeamView` and steers).

Submit it with::

    odg-env league submit guard --path examples --defender league_submission_defender:policy
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig
from odg_env.eval.scripted import TeamPolicyBase


class GuardDefenders(TeamPolicyBase):
    """Stand between the target and the nearest live attacker, at a third of the way."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        v = self.parse(obs)  # positions relative to the target (at the origin)
        dist = np.linalg.norm(v.foes, axis=-1)  # (B, n, m): distance of each attacker to the target
        dist = np.where(v.foes_alive, dist, np.inf)
        nearest = np.take_along_axis(v.foes, dist.argmin(axis=-1)[..., None, None], axis=2)[:, :, 0]
        goal = np.where(np.isfinite(dist.min(axis=-1))[..., None], nearest / 3.0, 0.0)
        return self.steer(v, goal)


def policy(config: ODGConfig, team: str) -> GuardDefenders:
    """The factory ``(config, team) -> policy`` that ``module:attr`` specs call."""
    if team != "defender":
        raise ValueError(f"this example plays only the defenders, asked for the {team}s")
    return GuardDefenders(config, "defender")
