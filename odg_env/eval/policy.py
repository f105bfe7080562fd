"""The policy protocol shared by the Gymnasium views, the trainers, the scripted policies and the evaluation.

A *team policy* maps a batch of one team's observations to that team's actions::

    actions = policy.act(obs)   # obs: (B, n_team, obs_dim) float32 -> actions: (B, n_team, 2) in [-1, 1]

``obs`` holds, for each of ``B`` worlds, the observations of that team's agents in global order (see
:mod:`odg_env.envs.parallel` for the layout). Rows of frozen agents still hold an observation; their actions are
ignored. Anything with such an ``act`` method is a policy: a scripted controller, a trained actor, a
wrapper around another library's model.

Policies that keep state or randomness across steps may also implement ``reset(seed)``, called at the
start of an evaluation or an episode batch with an int seed or ``None``.
"""

from __future__ import annotations

from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

Team = Literal["defender", "attacker"]
TEAMS: tuple[Team, ...] = ("defender", "attacker")


@runtime_checkable
class Policy(Protocol):
    """Anything that maps ``(B, n_team, obs_dim)`` observations to ``(B, n_team, 2)`` actions."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]: ...


def check_team(team: str) -> Team:
    """Validate a team name."""
    if team not in TEAMS:
        raise ValueError(f"team must be one of {TEAMS}, got {team!r}")
    return team  # type: ignore[return-value]


def check_policy_output(
    actions: object, shape: tuple[int, int, int], who: str = "policy"
) -> NDArray[np.float32]:
    """Validate what a policy returned: an array of ``shape``, finite. Returns it as float32."""
    try:
        a = np.asarray(actions, dtype=np.float32)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{who} returned non-numeric actions: {type(actions).__name__}") from err
    if a.shape != shape:
        raise ValueError(f"{who} returned actions of shape {a.shape}, expected {shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{who} returned non-finite actions")
    return a
