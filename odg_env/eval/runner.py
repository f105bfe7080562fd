"""Batched evaluation of one defender policy against one attacker policy.

:func:`evaluate` plays exactly ``episodes`` episodes of one game between a defender policy and an attacker
policy on the batched core (``num_worlds`` episodes at a time) and returns an :class:`EvalResult` with
outcome rates, returns and lengths, each with a 95% percentile-bootstrap confidence interval
(:func:`odg_env.eval.stats.bootstrap_ci`, the interval rliable computes by default). Everything is seeded:
world ``k`` starts from ``seed + k`` and keeps its own generator, and the policies get ``reset(seed)``, so
the same call gives the same numbers.

Which episodes count is fixed before they are played (the first ``episodes`` started), so short
episodes are not over-represented. The leaderboard built on it is :mod:`odg_env.eval.leaderboard`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from odg_env.config import ODGConfig, make_config
from odg_env.eval.policy import PolicySpec, check_policy_output, resolve_policy
from odg_env.eval.stats import Estimate
from odg_env.sim import BatchedODG, make_backend
from odg_env.sim.batched import available_memory
from odg_env.sim.state import OUTCOMES


@dataclass
class EvalResult:
    """The outcome of :func:`evaluate`; ``to_dict()`` is the JSON record the leaderboard stores."""

    defenders: str
    attackers: str
    config: dict[str, Any]
    episodes: int
    seed: int
    outcomes: dict[str, int]
    attackers_win_rate: Estimate
    defenders_win_rate: Estimate
    timeout_rate: Estimate
    defender_return: Estimate
    attacker_return: Estimate
    length: Estimate
    crashes: Estimate
    per_episode: dict[str, list[Any]] = field(repr=False)

    def to_dict(self, per_episode: bool = False) -> dict[str, Any]:
        out = asdict(self)
        if not per_episode:
            out.pop("per_episode")
        return out

    def table(self) -> str:
        rows = [
            f"{self.defenders} (defenders) vs {self.attackers} (attackers), {self.episodes} episodes, seed {self.seed}",
            f"  attackers win   {self.attackers_win_rate}",
            f"  defenders win   {self.defenders_win_rate}",
            f"  timeout         {self.timeout_rate}",
            f"  defender return {self.defender_return}",
            f"  attacker return {self.attacker_return}",
            f"  length          {self.length}",
            f"  crashes         {self.crashes}",
        ]
        return "\n".join(rows)


#: Bytes an evaluated episode holds at the peak: its five records as Python objects, their copies in a
#: JSON result, and the bootstrap's share (generous: measured at about 400).
RECORD_BYTES = 1024


def check_record_memory(episodes: int) -> None:
    """Refuse ``episodes`` whose records would exceed the memory available, with the estimate."""
    need = int(episodes) * RECORD_BYTES
    free = available_memory(make_backend("numpy"))
    if free is not None and need > free:
        raise ValueError(
            f"episodes={episodes} needs about {need / 2**30:.2f} GiB for its per-episode records, more "
            f"than the {free / 2**30:.2f} GiB available"
        )


def _name(spec: PolicySpec) -> str:
    return spec if isinstance(spec, str) else type(spec).__name__


def evaluate(
    defenders: PolicySpec,
    attackers: PolicySpec,
    config: ODGConfig | None = None,
    *,
    episodes: int = 1000,
    num_worlds: int = 256,
    seed: int = 0,
    trust_pickle: bool = False,
    **config_kwargs: Any,
) -> EvalResult:
    """Play ``episodes`` episodes between two team policies and summarise them.

    Args:
        defenders: The defender policy (object, anchor name or ``"module:attr"``).
        attackers: The attacker policy.
        config: The game; keyword arguments override its fields (or build it, when ``config`` is None).
        episodes: Episodes to play.
        num_worlds: Episodes played at once.
        seed: World ``k`` starts from ``seed + k``; the policies get ``reset(seed)``.
        trust_pickle: Allow SB3 ``*.zip`` policy specs, which are unpickled (see
            :func:`~odg_env.eval.policy.resolve_policy`).

    Raises:
        ValueError: for bad counts or seeds, or ``episodes`` whose per-episode records would not fit in
            the memory available (the message gives the estimate), before anything is played.

    Per-episode returns are per agent: the sum over the episode of the team's rewards divided by the team size.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive int, got {episodes!r}")
    if isinstance(num_worlds, bool) or not isinstance(num_worlds, int) or num_worlds < 1:
        raise ValueError(f"num_worlds must be a positive int, got {num_worlds!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    config = make_config(config, **config_kwargs)
    check_record_memory(episodes)
    b = min(num_worlds, episodes)
    nd, na = config.n_defenders, config.n_attackers
    pol_d = resolve_policy(defenders, config, "defender", seed=seed, trust_pickle=trust_pickle)
    pol_a = resolve_policy(attackers, config, "attacker", seed=seed + 1, trust_pickle=trust_pickle)
    for pol, s in ((pol_d, seed), (pol_a, seed + 1)):
        reset = getattr(pol, "reset", None)
        if callable(reset):
            reset(s)

    sim = BatchedODG(config, b)
    obs = sim.reset(seed=seed)
    ret = np.zeros((b, 2))
    crashes = np.zeros(b, dtype=np.int64)
    counted = np.ones(b, dtype=bool)
    started = b
    rec: dict[str, list[Any]] = {
        k: [] for k in ("outcome", "length", "defender_return", "attacker_return", "crashes")
    }
    actions = np.zeros((b, config.n_agents, 2))
    while len(rec["outcome"]) < episodes:
        actions[:, :nd] = check_policy_output(
            pol_d.act(obs[:, :nd]), (b, nd, 2), f"defender policy {_name(defenders)}"
        )
        actions[:, nd:] = check_policy_output(
            pol_a.act(obs[:, nd:]), (b, na, 2), f"attacker policy {_name(attackers)}"
        )
        out = sim.step(actions)
        ret[:, 0] += out.rewards[:, :nd].sum(axis=1) / nd
        ret[:, 1] += out.rewards[:, nd:].sum(axis=1) / na
        crashes += out.events.crashed.sum(axis=1)
        ended = out.outcome != 0
        for k in np.flatnonzero(ended & counted):
            rec["outcome"].append(OUTCOMES[out.outcome[k]])
            rec["length"].append(int(sim.steps[k]))
            rec["defender_return"].append(float(ret[k, 0]))
            rec["attacker_return"].append(float(ret[k, 1]))
            rec["crashes"].append(int(crashes[k]))
        for k in np.flatnonzero(ended):
            if counted[k] and started < episodes:
                started += 1
            else:
                counted[k] = False
        obs = out.obs
        if ended.any():
            ret[ended] = 0.0
            crashes[ended] = 0
            obs = sim.reset(mask=ended)

    outcome = np.array(rec["outcome"])

    def est(x: Any, k: int) -> Estimate:
        return Estimate.of(np.asarray(x, dtype=np.float64), seed=seed + k)

    return EvalResult(
        defenders=_name(defenders),
        attackers=_name(attackers),
        config=config.to_dict(),
        episodes=episodes,
        seed=seed,
        outcomes={k: int((outcome == k).sum()) for k in OUTCOMES[1:]},
        attackers_win_rate=est(outcome == "attackers_win", 0),
        defenders_win_rate=est(outcome == "defenders_win", 1),
        timeout_rate=est(outcome == "timeout", 2),
        defender_return=est(rec["defender_return"], 3),
        attacker_return=est(rec["attacker_return"], 4),
        length=est(rec["length"], 5),
        crashes=est(rec["crashes"], 6),
        per_episode=rec,
    )
