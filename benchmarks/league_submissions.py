"""The ten submissions of the league speed benchmark (``bench_league.py``), each playing both teams.

Built from the examples, the scripted policies and the trained actors, as researchers would submit them:

| name               | defenders                                        | attackers                                      |
|--------------------|--------------------------------------------------|------------------------------------------------|
| ``examples``       | ``examples/league_submission_defender.py`` (guard) | ``examples/league_submission_attacker.py`` (dodge) |
| ``fa_maddpg-run``  | the run folder ``results/runs/{preset}/fa_maddpg/seed0`` (its ``policy.npz``) | the same        |
| ``maddpg-run``     | ``results/runs/{preset}/maddpg/seed0``            | the same                                       |
| ``masked-run``     | ``results/runs/{preset}/masked/seed0``            | the same                                       |
| ``nearest``        | :class:`InterceptDefenders` ``assignment="nearest"`` | :class:`HeadForTargetAttackers` ``avoid_gain=1`` |
| ``short``          | :class:`InterceptDefenders` ``horizon=20``       | :class:`HeadForTargetAttackers` ``avoid_radius=0.3, commit_margin=0.2`` |
| ``noisy-<k>``, k = 0..3 | the shipped ``fa_maddpg``, ``maddpg``, ``masked``, ``fa_maddpg`` actors with every weight scaled by ``1 + 0.05 N(0, 1)`` (seed ``k``), as ``.npz`` files | the same |

The run folders hold the same weights as the shipped opponents but are different files, hence
different policies for the store (every match is played); the ``noisy`` actors stand for further
trained submissions of the trained actors' size.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from odg_env.config import PRESETS, ODGConfig
from odg_env.eval.league import Entry, make_submission
from odg_env.eval.opponents import opponent_path
from odg_env.eval.policy import Policy, Team
from odg_env.eval.scripted import HeadForTargetAttackers, InterceptDefenders
from odg_env.eval.weights import load_mlp_policy, save_mlp_policy

ROOT = Path(__file__).resolve().parents[1]


def nearest(config: ODGConfig, team: Team) -> Policy:
    """Scripted variant: defenders chase their soonest intercept; attackers sidestep less."""
    if team == "defender":
        return InterceptDefenders(config, assignment="nearest")
    return HeadForTargetAttackers(config, avoid_gain=1.0)


def short(config: ODGConfig, team: Team) -> Policy:
    """Scripted variant: defenders look 20 steps ahead; attackers avoid late and commit early."""
    if team == "defender":
        return InterceptDefenders(config, horizon=20)
    return HeadForTargetAttackers(config, avoid_radius=0.3, commit_margin=0.2)


def _noisy(folder: Path, k: int, algo: str) -> tuple[str, str]:
    rng = np.random.default_rng(k)
    for preset in PRESETS:
        config = ODGConfig.from_kwargs(preset=preset)
        for team in ("defender", "attacker"):
            src = load_mlp_policy(opponent_path(algo, config, team), config, team)  # type: ignore[arg-type]
            layers = [
                (w * (1 + 0.05 * rng.standard_normal(w.shape)), b * (1 + 0.05 * rng.standard_normal(b.shape)))
                for w, b in src.layers
            ]
            save_mlp_policy(
                folder / f"noisy{k}-{preset}-{team}.npz",
                layers,
                activation=src.activation,
                team=team,  # type: ignore[arg-type]
                config=config,
                per_agent=src.per_agent,
                output=src.output,
            )
    return tuple(str(folder / f"noisy{k}-{{preset}}-{team}.npz") for team in ("defender", "attacker"))  # type: ignore[return-value]


def submissions(folder: Path, *, probe: bool = True) -> list[Entry]:
    """The ten submissions (``noisy`` weights written to ``folder``), probed unless ``probe`` is false."""
    examples = str(ROOT / "examples")
    import sys

    for p in (examples, str(Path(__file__).resolve().parent)):
        if p not in sys.path:
            sys.path.insert(0, p)
    specs: list[tuple[str, str, str]] = [
        ("examples", "league_submission_defender:policy", "league_submission_attacker:policy"),
    ]
    for algo in ("fa_maddpg", "maddpg", "masked"):
        run = str(ROOT / f"results/runs/{{preset}}/{algo}/seed0")
        specs.append((f"{algo}-run", run, run))
    specs += [("nearest", "league_submissions:nearest", "league_submissions:nearest")]
    specs += [("short", "league_submissions:short", "league_submissions:short")]
    for k, algo in enumerate(("fa_maddpg", "maddpg", "masked", "fa_maddpg")):
        specs.append((f"noisy-{k}", *_noisy(folder, k, algo)))
    out: list[Entry] = []
    for name, d, a in specs:
        out.append(make_submission(name, d, a, taken=[e.name for e in out], probe=probe))
    return out
