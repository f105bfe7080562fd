"""Rebuild the league's shipped reference opponents (safe ``.npz`` weights) and check each against its source.

Two sources, one command:

- every ``<runs>/<preset>/<algorithm>/seed<k>/`` with ``k`` in ``--seeds`` that holds a ``policy.npz`` or
  ``checkpoint.pt`` (the layout of ``fa-maddpg reproduce``: FA-MADDPG, MADDPG and masked) gives
  ``<algorithm>-<preset>-seed<k>-defender.npz`` and ``...-attacker.npz``, the team's actors as one MLP per
  agent (``per_agent``, ReLU hidden layers, tanh output);
- the baselines' reference actors of ``--baselines`` (``baselines/reference``, the best of BASELINES.md:
  the IPPO attackers, the agent-index + behaviour-cloning + PPO defenders and the residual PPO teams)
  give ``ippo-<preset>-seed<k>-attacker.npz``, ``ippo_bc-<preset>-seed<k>-defender.npz`` and
  ``ippo_residual-<preset>-seed<k>-<team>.npz`` for ``k`` in ``--baseline-seeds`` (their own seeds: the
  trained runs' ``--seeds`` may differ).

Every file is written deflated in the pickle-free format of :mod:`odg_env.eval.weights` (float32
arrays, as trained), then read back and checked against its source: the actions of the shipped file
and of the source (the run folder through :func:`odg_env.eval.policy.resolve_policy`, or the baseline's
file) on seeded observations of every crash mode must agree to 1e-6. The league's registry
(:mod:`odg_env.eval.opponents`) lists whatever files are there.

Usage::

    python scripts/export_reference_opponents.py      # --runs results/runs --seeds 0,5,6
                                                       # --baselines baselines/reference --baseline-seeds 0,1,2
                                                       # --out odg_env/eval/opponents
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from odg_env.config import CRASH_MODES, PRESETS, ODGConfig
from odg_env.eval.policy import Policy, Team, resolve_policy, team_rows
from odg_env.eval.weights import load_mlp_policy, save_mlp_policy

#: The baselines shipped: ``(algorithm, file stem pattern, team)`` (``{preset}`` and ``{seed}`` filled).
BASELINES: tuple[tuple[str, str, Team], ...] = (
    ("ippo", "ippo_attacker_{preset}_s{seed}", "attacker"),
    ("ippo_bc", "ippo_bc_defender_{preset}_s{seed}", "defender"),
    ("ippo_residual", "ippo_residual_attacker_{preset}_s{seed}", "attacker"),
    ("ippo_residual", "ippo_residual_defender_{preset}_s{seed}", "defender"),
)


def check_against(shipped: Path, source: Policy, config: ODGConfig, team: Team, atol: float = 1e-6) -> float:
    """The largest action difference of ``shipped`` and ``source`` on seeded observations.

    Raises:
        ValueError: when it exceeds ``atol``.
    """
    from odg_env.sim import BatchedODG

    policy = load_mlp_policy(shipped, config, team)
    worst = 0.0
    for mode in CRASH_MODES:
        c = ODGConfig.from_kwargs(**{**config.to_dict(), "crash_mode": mode})
        sim = BatchedODG(c, 64)
        obs = np.asarray(sim.reset(seed=7), dtype=np.float32)[:, team_rows(c, team)]
        got, want = policy.act(obs), np.asarray(source.act(obs), dtype=np.float32)
        worst = max(worst, float(np.abs(got - want).max()))
    if not worst <= atol:
        raise ValueError(f"{shipped} differs from its source by {worst:.3g} (> {atol})")
    return worst


def export_run(run: Path, out: Path) -> list[tuple[Path, float]]:
    """Write and check the two team files of one run directory; returns ``(path, max difference)``."""
    from fa_maddpg.policy import _load_actor_arrays

    config, actors = _load_actor_arrays(run)
    env = config.env_config()
    written = []
    for team in ("defender", "attacker"):
        rows = team_rows(env, team)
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
        path = save_mlp_policy(
            out / name,
            layers,
            activation="relu",
            team=team,
            config=env,
            meta=meta,
            per_agent=True,
            output="tanh",
            compress=True,
        )
        written.append((path, check_against(path, resolve_policy(str(run), env, team), env, team)))
    return written


def export_baseline(
    src: Path, algorithm: str, preset: str, seed: int, team: Team, out: Path
) -> tuple[Path, float]:
    """Re-save one baseline reference actor under the registry's name (deflated) and check it."""
    source = load_mlp_policy(src)
    meta = {
        **source.meta,
        "algorithm": algorithm,
        "train_seed": seed,
        "source": f"{src.parent.name}/{src.name}",
    }
    path = save_mlp_policy(
        out / f"{algorithm}-{preset}-seed{seed}-{team}.npz",
        source.layers,
        activation=source.activation,
        team=team,
        config=source.config,
        meta=meta,
        per_agent=source.per_agent,
        output=source.output,
        joint=source.joint,
        residual=source.residual,
        compress=True,
    )
    return path, check_against(path, source, source.config, team)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="results/runs", help="the trained runs' root (default: %(default)s)")
    p.add_argument("--seeds", default="0,5,6", help="training seeds to ship (default: %(default)s)")
    p.add_argument(
        "--baselines", default="baselines/reference", help="the baselines' actors (default: %(default)s)"
    )
    p.add_argument(
        "--baseline-seeds",
        default="0,1,2",
        help="the baselines' training seeds to ship, every one per preset (default: %(default)s)",
    )
    p.add_argument("--out", default="odg_env/eval/opponents", help="destination (default: %(default)s)")
    args = p.parse_args(argv)
    try:
        seeds = sorted({int(s) for s in args.seeds.split(",")})
    except ValueError:
        p.error(f"--seeds must be comma-separated ints, got {args.seeds!r}")
    try:
        base_seeds = sorted({int(s) for s in args.baseline_seeds.split(",")})
    except ValueError:
        p.error(f"--baseline-seeds must be comma-separated ints, got {args.baseline_seeds!r}")
    runs, out, base = Path(args.runs), Path(args.out), Path(args.baselines)
    out.mkdir(parents=True, exist_ok=True)
    written: list[tuple[Path, float]] = []
    for run in sorted(runs.glob("*/*/seed*")):
        m = re.fullmatch(r"seed(\d+)", run.name)
        if run.parent.parent.name not in PRESETS or m is None or int(m[1]) not in seeds:
            continue
        if (run / "policy.npz").exists() or (run / "checkpoint.pt").exists():
            written += export_run(run, out)
    for algorithm, pattern, team in BASELINES:
        for preset in PRESETS:
            files = [base / (pattern.format(preset=preset, seed=s) + ".npz") for s in base_seeds]
            if all(f.is_file() for f in files):  # a preset is shipped with every seed or not at all
                written += [
                    export_baseline(f, algorithm, preset, s, team, out)
                    for f, s in zip(files, base_seeds, strict=True)
                ]
    if not written:
        print(f"no trained runs under {runs} nor baselines under {base}", file=sys.stderr)
        return 1
    for path, diff in written:
        print(f"{path} ({path.stat().st_size / 1024:.0f} KiB, max |action - source| {diff:.1e})")
    total = sum(p.stat().st_size for p in out.glob("*.npz"))
    print(f"{len(written)} files checked against their sources; {out}: {total / 2**20:.2f} MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
