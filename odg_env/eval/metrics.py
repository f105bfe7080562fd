"""The episode metrics of the project, with one definition used everywhere.

Every place that reports how a game went (the league of :mod:`odg_env.eval.league`, the evaluation
runner :func:`odg_env.eval.runner.evaluate`, the FA-MADDPG execution evaluation of
:mod:`fa_maddpg.common.evaluation`, the SB3 baseline's comparison of :mod:`odg_baselines.sb3_ippo`)
computes its numbers from per-episode records with :func:`summarize`:

- ``attackers_win_rate``: fraction of episodes that end because an attacker hit the target;
- ``defenders_win_rate``: fraction that end because every attacker was intercepted (frozen);
- ``timeout_rate``: fraction truncated at ``max_cycles`` with neither of the above;
- ``completion_rate``: the paper's task completion, ``attackers_win_rate + defenders_win_rate``
  (``1 - timeout_rate``);
- ``average_reward``: the paper's "average reward of all agents": per episode, the mean over all ``N``
  agents of each agent's summed reward over the episode (a frozen agent earns nothing after its crash);
  then the mean over episodes;
- ``defender_return``, ``attacker_return``: the same per-agent mean within one team;
- ``length``: mean episode length in steps.

A team's *win rate* is its own outcome rate: ``defenders_win_rate`` for defenders,
``attackers_win_rate`` for attackers (:func:`team_win_rate`); a timeout is a win for neither team.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odg_env.sim.state import ATTACKERS_WIN, DEFENDERS_WIN, OUTCOMES, TIMEOUT

#: The metrics :func:`summarize` returns, in display order, with their one-line definitions.
METRICS: dict[str, str] = {
    "attackers_win_rate": "fraction of episodes in which an attacker hits the target",
    "defenders_win_rate": "fraction of episodes in which every attacker is intercepted",
    "timeout_rate": "fraction of episodes truncated at max_cycles with neither outcome",
    "completion_rate": "the paper's task completion: attackers_win_rate + defenders_win_rate",
    "average_reward": "mean over episodes of the mean over all agents of each agent's episode return",
    "defender_return": "mean over episodes of the mean defender's episode return",
    "attacker_return": "mean over episodes of the mean attacker's episode return",
    "length": "mean episode length in steps",
}


def outcome_codes(outcomes: ArrayLike) -> NDArray[np.int8]:
    """Outcome codes (:data:`odg_env.sim.state.OUTCOMES` indices) from codes or names.

    Raises:
        ValueError: for a name that is not an outcome of a finished episode, or a code out of range.
    """
    a = np.asarray(outcomes)
    if not a.size:  # no episode (an empty list is float64 to numpy)
        return np.zeros(a.shape, dtype=np.int8)
    if a.dtype.kind in "US":
        names = {n: i for i, n in enumerate(OUTCOMES) if i}
        bad = sorted({str(x) for x in a.ravel().tolist()} - set(names))
        if bad:
            raise ValueError(f"unknown outcome names {bad}; expected some of {sorted(names)}")
        return np.array([names[str(x)] for x in a.ravel().tolist()], dtype=np.int8).reshape(a.shape)
    if a.dtype.kind not in "iu":
        raise TypeError(f"outcomes must be int codes or names, got dtype {a.dtype}")
    if a.size and (a.min() < ATTACKERS_WIN or a.max() > TIMEOUT):
        raise ValueError(
            f"outcome codes must be in [{ATTACKERS_WIN}, {TIMEOUT}], got {sorted(set(a.ravel()))}"
        )
    return a.astype(np.int8)


def team_win_rate(outcomes: ArrayLike, team: str) -> float:
    """``team``'s win rate: its own outcome rate (a timeout is a win for neither team)."""
    code = {"defender": DEFENDERS_WIN, "attacker": ATTACKERS_WIN}.get(team)
    if code is None:
        raise ValueError(f"team must be 'defender' or 'attacker', got {team!r}")
    o = outcome_codes(outcomes)
    return float(np.mean(o == code)) if o.size else float("nan")


def summarize(
    outcomes: ArrayLike,
    lengths: ArrayLike,
    defender_return: ArrayLike,
    attacker_return: ArrayLike,
    n_defenders: int,
    n_attackers: int,
) -> dict[str, Any]:
    """The metrics of :data:`METRICS` (and the outcome counts) of finished episodes.

    Args:
        outcomes: Per-episode outcome codes or names.
        lengths: Per-episode lengths in steps.
        defender_return, attacker_return: Per-episode per-agent team returns (the team's summed reward
            divided by the team size).
        n_defenders, n_attackers: Team sizes (to weight the teams in ``average_reward``).

    Returns:
        ``{"episodes", "outcome_counts", <metric>: float ...}``; rates are NaN for zero episodes.
    """
    o = outcome_codes(outcomes)
    n = int(o.size)
    d = np.asarray(defender_return, dtype=np.float64)
    a = np.asarray(attacker_return, dtype=np.float64)
    ln = np.asarray(lengths, dtype=np.float64)
    if not (d.shape == a.shape == ln.shape == o.shape):
        raise ValueError(
            f"per-episode arrays differ in shape: outcomes {o.shape}, lengths {ln.shape}, "
            f"defender_return {d.shape}, attacker_return {a.shape}"
        )

    def mean(x: NDArray[Any]) -> float:
        return float(np.mean(x)) if n else float("nan")

    total = n_defenders + n_attackers
    return {
        "episodes": n,
        "outcome_counts": {OUTCOMES[c]: int((o == c).sum()) for c in (ATTACKERS_WIN, DEFENDERS_WIN, TIMEOUT)},
        "attackers_win_rate": mean(o == ATTACKERS_WIN),
        "defenders_win_rate": mean(o == DEFENDERS_WIN),
        "timeout_rate": mean(o == TIMEOUT),
        "completion_rate": mean(o != TIMEOUT),
        "average_reward": mean((n_defenders * d + n_attackers * a) / total),
        "defender_return": mean(d),
        "attacker_return": mean(a),
        "length": mean(ln),
    }
