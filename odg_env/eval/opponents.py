"""The reference opponents shipped with the package: trained team policies as safe ``.npz`` weights.

The files live in ``odg_env/eval/opponents/`` (package data), one per algorithm, preset, training seed
and team: ``<algorithm>-<preset>-seed<k>-<team>.npz`` in the pickle-free format of
:mod:`odg_env.eval.weights` (float32 arrays, deflated). ``scripts/export_reference_opponents.py``
rebuilds them all with one command and checks each against its source:

| algorithm   | teams     | presets            | seeds | source                                              |
|-------------|-----------|--------------------|-------|-----------------------------------------------------|
| `fa_maddpg` | both      | 3v3, 3v4, 3v5, 4v3 | 0,5,6 | ``results/runs/<preset>/fa_maddpg/seed<k>``         |
| `maddpg`    | both      | 3v3, 3v4, 3v5, 4v3 | 0,5,6 | ``results/runs/<preset>/maddpg/seed<k>``            |
| `masked`    | both      | 3v3, 3v4, 3v5, 4v3 | 0,5,6 | ``results/runs/<preset>/masked/seed<k>``            |
| `ippo`      | attackers | 3v3, 3v4, 3v5, 4v3 | 0-2   | ``baselines/reference/ippo_attacker_<preset>_s<k>.npz`` |
| `ippo_bc`   | defenders | 3v3, 3v4, 3v5, 4v3 | 0-2   | ``baselines/reference/ippo_bc_defender_<preset>_s<k>.npz`` |
| `ippo_residual` | both  | 3v3, 3v4, 3v5, 4v3 | 0-2   | ``baselines/reference/ippo_residual_<team>_<preset>_s<k>.npz`` |

The trained runs keep their weights (``policy.npz``) in the repository for seeds 0, 5 and 6 (the
reproduction's other seeds keep their logs only); the script exports every seed of ``--seeds``
(default 0, 5, 6) whose weights are there. For other seeds, retrain them into a fresh folder
(``fa-maddpg reproduce --out /tmp/repro --seeds 1 2 --report ''``, which keeps each run's
``policy.npz``; 24 runs of 8,000 episodes, 4-7 minutes each on one core of the 2-core machine), then
``python scripts/export_reference_opponents.py --runs /tmp/repro/runs --seeds 1,2`` ships them too
(about 70 KB per file: 5.2 MB for the 72 files of three seeds, plus 2.8 MB of baselines). The baselines' actors
are trained by ``scripts/train_reference_baselines.sh`` (the commands of ``BASELINES.md``, one run at a
time, resumable), which copies each into ``baselines/reference/``; a preset's baseline is shipped only
with all of ``--seeds``.

The registry is the folder, so adding a file is enough to add an opponent or a seed.

The spec ``"opponent:<algorithm>"`` (or ``"opponent:<algorithm>-seed<k>"``) of
:func:`odg_env.eval.policy.resolve_policy` loads the file of the game's preset. The league uses every
algorithm here as one entry of the background population (:func:`odg_env.eval.league.opponent_entries`),
for each team it has in every preset of the league's definition, with the seeds shipped for all those
presets as the entry's runs (they share each match's episodes; see :mod:`odg_env.eval.league`): the
baselines play one team each (``ippo`` attackers, ``ippo_bc`` defenders) or both (``ippo_residual``,
residual PPO on the scripted teams, whose files name the scripted base), with seeds 0-2, in every
league, the full ``odg-league-v0`` included.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path

from odg_env.config import PRESETS, ODGConfig

#: The folder of the shipped weights.
OPPONENTS_DIR = Path(__file__).with_name("opponents")

_NAME = re.compile(
    r"(?P<algo>[A-Za-z0-9_]+)-(?P<preset>\d+v\d+)-seed(?P<seed>\d+)-(?P<team>defender|attacker)\.npz"
)


def registry(folder: Path = OPPONENTS_DIR) -> dict[str, dict[str, dict[int, dict[str, Path]]]]:
    """``{algorithm: {preset: {seed: {team: path}}}}`` of the files in ``folder``."""
    out: dict[str, dict[str, dict[int, dict[str, Path]]]] = {}
    for path in sorted(folder.glob("*.npz")):
        m = _NAME.fullmatch(path.name)
        if m is None:
            continue
        seeds = out.setdefault(m["algo"], {}).setdefault(m["preset"], {})
        seeds.setdefault(int(m["seed"]), {})[m["team"]] = path
    return out


def algorithms() -> list[str]:
    """The shipped algorithms, sorted."""
    return sorted(registry())


def seeds(algorithm: str, team: str | None = None, presets: Iterable[str] | None = None) -> list[int]:
    """The training seeds shipped for ``algorithm`` in every preset of ``presets``.

    Args:
        algorithm: A shipped algorithm.
        team: ``"defender"`` or ``"attacker"``; ``None``: seeds shipped for both teams.
        presets: Presets that must all have the seed (default: every preset of
            :data:`odg_env.config.PRESETS`).
    """
    reg = registry().get(algorithm, {})
    want = {"defender", "attacker"} if team is None else {team}
    common: set[int] | None = None
    for preset in PRESETS if presets is None else presets:
        have = {s for s, teams in reg.get(preset, {}).items() if want <= set(teams)}
        common = have if common is None else common & have
    return sorted(common or ())


def opponent_path(spec: str, config: ODGConfig, team: str) -> Path:
    """The file of ``"<algorithm>"`` or ``"<algorithm>-seed<k>"`` for ``config``'s preset and ``team``.

    Without a seed, the lowest shipped seed.

    Raises:
        ValueError: for an unknown algorithm, or a preset or seed that is not shipped (the message lists
            what is).
    """
    m = re.fullmatch(r"(?P<algo>[A-Za-z0-9_]+?)(?:-seed(?P<seed>\d+))?", spec)
    reg = registry()
    if m is None or m["algo"] not in reg:
        raise ValueError(f"unknown shipped opponent {spec!r}; shipped: {sorted(reg)}")
    preset = f"{config.n_defenders}v{config.n_attackers}"
    by_seed = reg[m["algo"]].get(preset)
    if not by_seed:
        raise ValueError(
            f"shipped opponent {m['algo']!r} has no {preset} policy; presets: {sorted(reg[m['algo']])}"
        )
    seed = int(m["seed"]) if m["seed"] is not None else min(by_seed)
    if seed not in by_seed or team not in by_seed[seed]:
        raise ValueError(f"shipped opponent {m['algo']!r} has no seed {seed} {team} for {preset}")
    return by_seed[seed][team]
