"""Speed benchmark of the league: 10 submissions + the anchors + the shipped opponents, both teams.

The population: the three scripted anchors, the shipped reference opponents (FA-MADDPG, MADDPG,
masked; both teams) and ``--submissions`` submissions playing both teams, each a per-agent MLP of the
trained actors' size (two hidden layers of 64, ReLU, tanh output) with its own random weights, in the
safe ``.npz`` format (distinct files, so no two share matches in the store). Every defender plays every
attacker on every scenario of the definition; matches run through the job runner (process backend by
default) and are written to a fresh SQLite store, as ``odg-env league run`` does.

The full benchmark (``--episodes 1000``, all 8 scenarios) is the issue's goal (< 10 minutes on 2
cores). ``--episodes`` and ``--scenarios`` give a reduced run; the script then extrapolates to the full
one by the number of env-steps (the reduced run plays fewer worlds per batch, so the extrapolation is
pessimistic), and says so; it also converts the workers' CPU time into the wall time on idle cores,
which is what to compare with the goal on a shared machine.

Usage::

    python benchmarks/bench_league.py                                   # the full league
    python benchmarks/bench_league.py --episodes 100 --scenarios 3v3-freeze,3v5-continue
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from odg_env.eval.benchmark import LeagueDefinition, Scenario
from odg_env.eval.league import Entry, population, run_league
from odg_env.eval.store import ResultsStore
from odg_env.eval.weights import save_mlp_policy


def make_submissions(folder: Path, n: int, seed: int = 0) -> list[Entry]:
    """``n`` both-team submissions: random per-agent MLPs (64-64, ReLU, tanh) for every preset."""
    from odg_env.config import PRESETS, ODGConfig

    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        for preset in PRESETS:
            c = ODGConfig.from_kwargs(preset=preset)
            for team, size in (("defender", c.n_defenders), ("attacker", c.n_attackers)):
                widths = [c.obs_dim, 64, 64, 2]
                layers = [
                    (
                        rng.normal(0, 1 / np.sqrt(widths[i]), (size, widths[i + 1], widths[i])),
                        rng.normal(0, 0.1, (size, widths[i + 1])),
                    )
                    for i in range(3)
                ]
                save_mlp_policy(
                    folder / f"sub{k}-{preset}-{team}.npz",
                    layers,
                    activation="relu",
                    team=team,  # type: ignore[arg-type]
                    config=c,
                    per_agent=True,
                    output="tanh",
                )
        out.append(
            Entry(
                f"sub{k}",
                "submission",
                (str(folder / f"sub{k}-{{preset}}-defender.npz"),),
                (str(folder / f"sub{k}-{{preset}}-attacker.npz"),),
            )
        )
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--submissions", type=int, default=10)
    p.add_argument(
        "--episodes", type=int, default=1000, help="episodes per match (default: 1000, the full run)"
    )
    p.add_argument(
        "--scenarios", default=None, help="a subset, e.g. 3v3-freeze,3v5-continue (default: all 8)"
    )
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--backend", default="process")
    p.add_argument("--out", default=None, help="write the result as JSON here")
    args = p.parse_args()
    full = LeagueDefinition()
    d = dataclasses.replace(full, episodes=args.episodes)
    if args.scenarios:
        scen = [Scenario.parse(s) for s in args.scenarios.split(",")]
        d = dataclasses.replace(
            d,
            presets=tuple(dict.fromkeys(s.preset for s in scen)),
            crash_modes=tuple(dict.fromkeys(s.crash_mode for s in scen)),
        )
    with tempfile.TemporaryDirectory() as tmp:
        subs = make_submissions(Path(tmp), args.submissions)
        entries = population(subs)
        n_def = sum(len(e.defender) for e in entries)
        n_att = sum(len(e.attacker) for e in entries)
        store = ResultsStore(Path(tmp) / "league.sqlite")
        t0 = time.perf_counter()
        cpu0 = os.times()
        run = run_league(entries, store, d, backend=args.backend, workers=args.workers)
        wall = time.perf_counter() - t0
        cpu1 = os.times()
    matches = len(d.scenarios) * n_def * n_att
    full_matches = len(full.scenarios) * n_def * n_att
    scale = (full_matches * full.episodes) / (matches * d.episodes)
    record = {
        "definition": d.to_dict(),
        "defender_runs": n_def,
        "attacker_runs": n_att,
        "matches": run.played,
        "env_steps": run.env_steps,
        "wall_s": wall,
        "env_steps_per_s": run.env_steps / wall,
        "parent_cpu_s": (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system),
        "children_cpu_s": (cpu1.children_user - cpu0.children_user),
        "load_average": os.getloadavg(),
        "cpus": os.cpu_count(),
        "full_matches": full_matches,
        "extrapolated_full_wall_s": wall * scale,
        # the workers' CPU time spread over the workers: the wall time on otherwise idle cores
        "extrapolated_full_idle_wall_s": (cpu1.children_user - cpu0.children_user) * scale / args.workers,
        "reduced": scale != 1.0,
    }
    print(
        f"{run.played} matches ({n_def} defender runs x {n_att} attacker runs x {len(d.scenarios)} scenarios), "
        f"{d.episodes} episodes each: {wall:.1f} s, {run.env_steps:,} env-steps, "
        f"{run.env_steps / wall:,.0f} env-steps/s ({args.backend}, {args.workers} workers, load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cpus)"
    )
    if scale != 1.0:
        print(
            f"extrapolated to the full league ({full_matches} matches x {full.episodes} episodes): "
            f"{wall * scale / 60:.1f} min (x{scale:.1f} the env-steps; an estimate, not a measurement)"
        )
    cpu = cpu1.children_user - cpu0.children_user
    print(
        f"workers' CPU time {cpu:.1f} s: {cpu * scale / args.workers / 60:.1f} min for the full league on "
        f"{args.workers} otherwise idle cores (an estimate from CPU time)"
    )
    if args.out:
        Path(args.out).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
