"""Batched evaluation of team policies, and the leaderboard built on it.

:func:`evaluate` plays exactly ``episodes`` episodes of one game between a defender policy and an attacker
policy on the batched core (``num_worlds`` episodes at a time) and returns an :class:`EvalResult` with
outcome rates, returns and lengths, each with a 95% percentile-bootstrap confidence interval (the
interval rliable computes by default). Everything is seeded: world ``k`` starts from ``seed + k`` and keeps
its own generator, and the policies get ``reset(seed)``, so the same call gives the same numbers.

Which episodes count is fixed before they are played (the first ``episodes`` started), so short
episodes are not over-represented.

:func:`leaderboard` evaluates submitted policies for one team against the fixed anchor opponents
(``random``, ``zero``, ``scripted``), beside the anchor policies themselves, and ranks them. A policy is
given as a :class:`~odg_env.policy.Policy` object, as one of the anchor names, or as ``"module:attr"``
where ``attr`` is a policy object or a factory ``attr(config, team) -> Policy``.
"""

from __future__ import annotations

import importlib
import platform
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig
from odg_env.core import BatchedODG
from odg_env.policies import POLICY_NAMES, make_policy
from odg_env.policy import Policy, Team, check_policy_output, check_team
from odg_env.rules import OUTCOMES

PolicySpec = str | Policy


def bootstrap_ci(
    values: NDArray[np.float64] | Sequence[float],
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile-bootstrap confidence interval of the mean (rliable's default method).

    Args:
        values: Samples, e.g. one per episode or one per training seed.
        reps: Bootstrap resamples.
        confidence: Coverage of the interval.
        seed: Seed of the resampling generator.
    """
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or len(x) == 0:
        raise ValueError(f"values must be a non-empty 1-D sequence, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("values must be finite")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if len(x) == 1:
        return float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), size=(reps, len(x)))].mean(axis=1)
    tail = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(means, [tail, 100.0 - tail])
    return float(lo), float(hi)


@dataclass(frozen=True)
class Estimate:
    """A mean with its 95% bootstrap confidence interval."""

    mean: float
    low: float
    high: float

    @classmethod
    def of(cls, values: NDArray[np.float64], seed: int = 0) -> Estimate:
        lo, hi = bootstrap_ci(values, seed=seed)
        return cls(float(np.mean(values)), lo, hi)

    def __str__(self) -> str:
        return f"{self.mean:.3f} [{self.low:.3f}, {self.high:.3f}]"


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


def resolve_policy(spec: PolicySpec, config: ODGConfig, team: Team, seed: int | None = None) -> Policy:
    """Turn a policy spec (object, anchor name or ``"module:attr"``) into a policy for ``team``."""
    check_team(team)
    if not isinstance(spec, str):
        if not callable(getattr(spec, "act", None)):
            raise TypeError(f"a policy needs an act(obs) method; got {type(spec).__name__}")
        return spec
    if spec in POLICY_NAMES:
        return make_policy(spec, config, team, seed=seed)
    if ":" not in spec:
        raise ValueError(f"policy must be one of {POLICY_NAMES} or 'module:attr', got {spec!r}")
    module_name, attr = spec.split(":", 1)
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"cannot import module {module_name!r} of policy {spec!r}: {err}") from err
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"module {module_name!r} has no attribute {attr!r} (policy {spec!r})")
        obj = getattr(obj, part)
    if isinstance(obj, type) or not callable(getattr(obj, "act", None)):
        if not callable(obj):
            raise TypeError(f"{spec!r} is neither a policy nor a factory(config, team)")
        obj = obj(config, team)
    if not callable(getattr(obj, "act", None)):
        raise TypeError(f"{spec!r} did not give a policy with an act(obs) method")
    return obj  # type: ignore[no-any-return]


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

    Per-episode returns are per agent: the sum over the episode of the team's rewards divided by the team size.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive int, got {episodes!r}")
    if isinstance(num_worlds, bool) or not isinstance(num_worlds, int) or num_worlds < 1:
        raise ValueError(f"num_worlds must be a positive int, got {num_worlds!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    if config is None:
        config = ODGConfig.from_kwargs(**config_kwargs)
    elif config_kwargs:
        config = config.replace(**config_kwargs)
    b = min(num_worlds, episodes)
    nd, na = config.n_defenders, config.n_attackers
    pol_d = resolve_policy(defenders, config, "defender", seed=seed)
    pol_a = resolve_policy(attackers, config, "attacker", seed=seed + 1)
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


# ---------------------------------------------------------------------------- leaderboard
ANCHORS: tuple[str, ...] = ("random", "zero", "scripted")


def leaderboard(
    team: Team,
    submissions: dict[str, PolicySpec] | None = None,
    config: ODGConfig | None = None,
    *,
    episodes: int = 1000,
    seed: int = 0,
    opponents: Sequence[str] = ANCHORS,
    progress: Callable[[str], None] | None = None,
    **config_kwargs: Any,
) -> dict[str, Any]:
    """Rank policies for ``team`` by their score against each anchor opponent.

    The score of a defender policy is the defence rate (episodes the attackers do not win); of an attacker
    policy, the attackers' win rate. The anchor policies are ranked beside the submissions.

    Returns:
        A JSON-friendly record: ``{"team", "config", "episodes", "seed", "versions", "rows"}``, rows sorted
        by mean score, each with per-opponent estimates.
    """
    check_team(team)
    if config is None:
        config = ODGConfig.from_kwargs(**config_kwargs)
    elif config_kwargs:
        config = config.replace(**config_kwargs)
    entries: dict[str, PolicySpec] = {f"anchor:{a}": a for a in ANCHORS}
    entries.update(submissions or {})
    rows: list[dict[str, Any]] = []
    for name, spec in entries.items():
        per_opp: dict[str, Any] = {}
        for opp in opponents:
            if progress is not None:
                progress(f"{name} vs {opp}")
            policy = resolve_policy(spec, config, team, seed=seed)
            if team == "defender":
                res = evaluate(policy, opp, config, episodes=episodes, seed=seed)
            else:
                res = evaluate(opp, policy, config, episodes=episodes, seed=seed)
            wins = np.array(res.per_episode["outcome"])
            score = (wins != "attackers_win") if team == "defender" else (wins == "attackers_win")
            ret = res.per_episode["defender_return" if team == "defender" else "attacker_return"]
            per_opp[opp] = {
                "score": asdict(Estimate.of(score.astype(np.float64), seed=seed)),
                "return": asdict(Estimate.of(np.asarray(ret, dtype=np.float64), seed=seed)),
                "outcomes": res.outcomes,
            }
        mean_score = float(np.mean([v["score"]["mean"] for v in per_opp.values()]))
        rows.append({"name": name, "mean_score": mean_score, "opponents": per_opp})
    rows.sort(key=lambda r: -float(r["mean_score"]))
    return {
        "team": team,
        "config": config.to_dict(),
        "episodes": episodes,
        "seed": seed,
        "versions": _versions(),
        "rows": rows,
    }


def format_leaderboard(board: dict[str, Any]) -> str:
    opps = list(board["rows"][0]["opponents"]) if board["rows"] else []
    score = "defence rate" if board["team"] == "defender" else "attack win rate"
    head = f"{'rank':<5}{'policy':<28}{'mean':>8}" + "".join(f"{'vs ' + o:>24}" for o in opps)
    lines = [
        f"ODG leaderboard: {board['team']}s, score = {score}, {board['episodes']} episodes per match, "
        f"seed {board['seed']}",
        head,
    ]
    for i, r in enumerate(board["rows"], 1):
        cells = ""
        for o in opps:
            s = r["opponents"][o]["score"]
            cells += f"{s['mean']:>8.3f} [{s['low']:.2f},{s['high']:.2f}]"
        lines.append(f"{i:<5}{r['name']:<28}{r['mean_score']:>8.3f}{cells}")
    return "\n".join(lines)


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("odg-env", "numpy", "gymnasium", "pettingzoo"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "unknown"
    return out
