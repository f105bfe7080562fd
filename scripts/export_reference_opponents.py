"""Convert trained runs' actors into the league's shipped reference opponents (safe ``.npz`` weights).

Every ``<runs>/<preset>/<algorithm>/seed<k>/`` that holds a ``policy.npz`` or ``checkpoint.pt`` (the
layout of ``fa-maddpg reproduce``) gives two files in ``odg_env/eval/opponents/``:
``<algorithm>-<preset>-seed<k>-defender.npz`` and ``...-attacker.npz``, the team's actors as one MLP per
agent in the pickle-free format of :mod:`odg_env.eval.weights` (``per_agent``, ReLU hidden layers, tanh
output), deflated. The league's registry (:mod:`odg_env.eval.opponents`) lists whatever files are there,
so adding seeds or algorithms is running this script on more runs.

Usage::

    python scripts/export_reference_opponents.py [--runs results/runs] [--out odg_env/eval/opponents]
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from odg_env.config import PRESETS
from odg_env.eval.weights import save_mlp_policy


def export_run(run: Path, out: Path) -> list[Path]:
    """Write the two team files of one run directory; returns their paths."""
    from fa_maddpg.policy import _load_actor_arrays

    config, actors = _load_actor_arrays(run)
    env = config.env_config()
    nd = env.n_defenders
    written = []
    for team, rows in (("defender", slice(0, nd)), ("attacker", slice(nd, None))):
        layers = [
            (actors[f"w{k}"][rows].transpose(0, 2, 1), actors[f"b{k}"][rows][:, 0, :])
            for k in range(config.layers + 1)
        ]
        name = f"{config.algorithm}-{config.scenario}-seed{config.seed}-{team}.npz"
        meta = {
            "algorithm": config.algorithm,
            "scenario": config.scenario,
            "train_seed": config.seed,
            "train_episodes": config.episodes,
            "source": f"{run.parent.parent.name}/{run.parent.name}/{run.name}",
        }
        written.append(
            save_mlp_policy(
                out / name,
                layers,
                activation="relu",
                team=team,  # type: ignore[arg-type]
                config=env,
                meta=meta,
                per_agent=True,
                output="tanh",
                compress=True,
            )
        )
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="results/runs", help="the runs' root (default: %(default)s)")
    p.add_argument("--out", default="odg_env/eval/opponents", help="destination (default: %(default)s)")
    args = p.parse_args(argv)
    runs, out = Path(args.runs), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    found = 0
    for run in sorted(runs.glob("*/*/seed*")):
        if run.parent.parent.name not in PRESETS or not re.fullmatch(r"seed\d+", run.name):
            continue
        if not ((run / "policy.npz").exists() or (run / "checkpoint.pt").exists()):
            continue
        for path in export_run(run, out):
            print(f"{path} ({path.stat().st_size / 1024:.0f} KiB)")
            found += 1
    if not found:
        print(f"no trained runs under {runs}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    raise SystemExit(main())
