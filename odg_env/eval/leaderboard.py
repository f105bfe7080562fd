"""The leaderboard: submitted team policies ranked against the fixed anchor opponents (deprecated).

Deprecated in favour of the league (:mod:`odg_env.eval.league`, ``odg-env league``), which plays every
submission against every other and the shipped opponents on all scenarios, with honest statistics.

:func:`leaderboard` evaluates submitted policies for one team against the anchor opponents (``random``,
``zero``, ``scripted``), beside the anchor policies themselves, and ranks them. A policy is given as a
:class:`~odg_env.eval.policy.Policy` object, as one of the anchor names, or as ``"module:attr"`` where
``attr`` is a policy object or a factory ``attr(config, team) -> Policy``.
"""

from __future__ import annotations

import platform
from collections.abc import Callable, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np

from odg_env.config import ODGConfig, make_config
from odg_env.eval.policy import PolicySpec, Team, check_team, resolve_policy
from odg_env.eval.runner import check_record_memory, evaluate
from odg_env.eval.stats import Estimate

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
    trust_pickle: bool = False,
    **config_kwargs: Any,
) -> dict[str, Any]:
    """Rank policies for ``team`` by their score against each anchor opponent.

    The score of a defender policy is the defence rate (episodes the attackers do not win); of an attacker
    policy, the attackers' win rate. The anchor policies are ranked beside the submissions.

    A submission is any spec of :func:`~odg_env.eval.policy.resolve_policy`. The preferred format for
    trained weights is the pickle-free ``*.npz`` of :mod:`odg_env.eval.weights`; SB3 ``*.zip`` files are
    unpickled on load and refused unless ``trust_pickle=True``.

    Returns:
        A JSON-friendly record: ``{"team", "config", "episodes", "seed", "versions", "rows"}``, rows sorted
        by mean score, each with per-opponent estimates.
    """
    check_team(team)
    config = make_config(config, **config_kwargs)
    check_record_memory(episodes)
    entries: dict[str, PolicySpec] = {f"anchor:{a}": a for a in ANCHORS}
    for name in submissions or {}:
        if name in entries or name in ANCHORS:
            raise ValueError(f"submission name {name!r} is taken by an anchor; choose another name")
    entries.update(submissions or {})
    rows: list[dict[str, Any]] = []
    for name, spec in entries.items():
        per_opp: dict[str, Any] = {}
        for opp in opponents:
            if progress is not None:
                progress(f"{name} vs {opp}")
            policy = resolve_policy(spec, config, team, seed=seed, trust_pickle=trust_pickle)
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
