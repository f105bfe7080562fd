"""Speed benchmark of the league: 10 submissions + the anchors + the shipped opponents, both teams.

This is the league of issue 10's speed goal, exactly: the three scripted anchors, the shipped
reference opponents (FA-MADDPG, MADDPG, masked: both teams; the baselines ``ippo``: attackers,
``ippo_bc``: defenders) and the ten both-team submissions of ``benchmarks/league_submissions.py`` (the
two examples as one entry, the three trained runs' folders, two scripted variants and four perturbed
trained actors): 17 defender entries x 17 attacker entries x the definition's 8 scenarios (16 x 16
before the baselines shipped for every preset), 1,000 episodes per match, through the job runner (process backend, 2
workers by default) into a fresh SQLite store, as ``odg-env league run`` does.

It prints the wall time, the matches, the env-steps (one step of one world) and env-steps/s, the
workers' CPU time and the load average before and after. ``--episodes`` and ``--scenarios`` give a
reduced run; the script then extrapolates to the full league by the number of episodes (an estimate,
and says so). On a shared machine the workers' CPU time divided by the workers is the wall time the
league would take on otherwise idle cores, the figure to compare with the goal there.

Usage::

    python benchmarks/bench_league.py --out league-bench.json          # the full league (the goal)
    python benchmarks/bench_league.py --episodes 200 --scenarios 3v4-freeze
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from odg_env.eval.benchmark import LeagueDefinition, Scenario
from odg_env.eval.league import population, run_league
from odg_env.eval.store import ResultsStore

sys.path.insert(0, str(Path(__file__).resolve().parent))
from league_submissions import submissions


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--submissions", type=int, default=10, help="the first N of the ten (default: %(default)s)"
    )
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
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        t_probe = time.perf_counter()
        subs = submissions(Path(tmp))[: args.submissions]
        t_probe = time.perf_counter() - t_probe
        entries = population(subs, definition=full)  # the full league's population, also in a reduced run
        n_def = sum(1 for e in entries if e.defender)
        n_att = sum(1 for e in entries if e.attacker)
        store = ResultsStore(Path(tmp) / "league.sqlite")
        t0 = time.perf_counter()
        cpu0 = os.times()
        run = run_league(entries, store, d, backend=args.backend, workers=args.workers)
        wall = time.perf_counter() - t0
        cpu1 = os.times()
    load1 = os.getloadavg()
    matches = len(d.scenarios) * n_def * n_att
    full_matches = len(full.scenarios) * n_def * n_att
    scale = (full_matches * full.episodes) / (matches * d.episodes)
    cpu = (cpu1.children_user - cpu0.children_user) + (cpu1.children_system - cpu0.children_system)
    record = {
        "definition": d.to_dict(),
        "entries": [e.name for e in entries],
        "defender_entries": n_def,
        "attacker_entries": n_att,
        "matches": run.played,
        "env_steps": run.env_steps,
        "wall_s": wall,
        "env_steps_per_s": run.env_steps / wall,
        "probe_s": t_probe,
        "parent_cpu_s": (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system),
        "workers_cpu_s": cpu,
        "load_average_before": load0,
        "load_average_after": load1,
        "cpus": os.cpu_count(),
        "backend": args.backend,
        "workers": args.workers,
        "full_matches": full_matches,
        "extrapolated_full_wall_s": wall * scale,
        # the workers' CPU time spread over the workers: the wall time on otherwise idle cores
        "extrapolated_full_idle_wall_s": cpu * scale / args.workers,
        "reduced": scale != 1.0,
    }
    print(
        f"{run.played} matches ({n_def} defender entries x {n_att} attacker entries x {len(d.scenarios)} "
        f"scenarios), {d.episodes} episodes each: {wall:.1f} s ({wall / 60:.2f} min), {run.env_steps:,} "
        f"env-steps, {run.env_steps / wall:,.0f} env-steps/s ({args.backend}, {args.workers} workers)"
    )
    print(
        f"workers' CPU time {cpu:.1f} s ({cpu / wall:.2f} cores busy on average); probing the submissions "
        f"{t_probe:.1f} s; load average {load0[0]:.1f} before, {load1[0]:.1f} after, on {os.cpu_count()} cpus"
    )
    if scale != 1.0:
        print(
            f"reduced run: extrapolated to the full league ({full_matches} matches x {full.episodes} "
            f"episodes), {wall * scale / 60:.1f} min from the wall time, {cpu * scale / args.workers / 60:.1f} "
            f"min on {args.workers} otherwise idle cores from the CPU time (estimates, not measurements)"
        )
    else:
        print(
            f"on {args.workers} otherwise idle cores (from the CPU time): {cpu / args.workers / 60:.2f} min"
        )
    if args.out:
        Path(args.out).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
