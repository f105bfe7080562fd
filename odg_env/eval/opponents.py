"""The reference opponents shipped with the package: trained team policies as safe ``.npz`` weights.

The files live in ``odg_env/eval/opponents/`` (package data), one per algorithm, preset, training seed
and team: ``<algorithm>-<preset>-seed<k>-<team>.npz`` in the pickle-free format of
:mod:`odg_env.eval.weights`. They are written by ``scripts/export_reference_opponents.py`` from trained
runs (the committed FA-MADDPG, MADDPG and masked seed-0 runs of ``results/runs``); the registry is the
folder, so adding a file is enough to add an opponent or a seed.

The spec ``"opponent:<algorithm>"`` (or ``"opponent:<algorithm>-seed<k>"``) of
:func:`odg_env.eval.policy.resolve_policy` loads the file of the game's preset; the league uses every
algorithm here as one entry of the background population (its seeds aggregated as training seeds).
"""

from __future__ import annotations

import re
from pathlib import Path

from odg_env.config import ODGConfig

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


def seeds(algorithm: str) -> list[int]:
    """The training seeds shipped for ``algorithm`` in every preset (those the league can use)."""
    presets = registry().get(algorithm, {})
    common: set[int] | None = None
    for by_seed in presets.values():
        have = {s for s, teams in by_seed.items() if len(teams) == 2}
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
