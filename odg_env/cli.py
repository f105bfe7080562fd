"""The ``odg-env`` command line.

``odg-env play`` (the default) runs episodes of the game through the PettingZoo Parallel API with
random actions for both teams and prints an outcome table.

``odg-env gif --out episode.gif`` saves one episode as an animated GIF (needs the ``render`` extra).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from odg_env.config import PRESETS
from odg_env.envs.parallel import parallel_env
from odg_env.sim.state import OUTCOMES


def play(
    preset: str = "3v3",
    episodes: int = 100,
    seed: int = 0,
    crash_mode: str = "freeze",
) -> dict[str, Any]:
    """Run ``episodes`` episodes with uniform random actions; return summary statistics."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    env = parallel_env(preset=preset, crash_mode=crash_mode)
    rng = np.random.default_rng(seed)
    outcomes: Counter[str] = Counter()
    lengths, crashes = [], []
    team_return: dict[str, list[float]] = {"defender": [], "attacker": []}
    for ep in range(episodes):
        env.reset(seed=seed + ep)
        totals = {"defender": 0.0, "attacker": 0.0}
        n_crash = 0
        outcome = "running"
        while env.agents:
            actions = {a: rng.uniform(-1.0, 1.0, 2).astype(np.float32) for a in env.agents}
            _, rewards, _, _, infos = env.step(actions)
            for a, r in rewards.items():
                totals[infos[a]["team"]] += r
                n_crash += infos[a]["crashed"]
                outcome = infos[a].get("outcome", outcome)
        outcomes[outcome] += 1
        lengths.append(env.world.step)
        crashes.append(n_crash)
        c = env.config
        team_return["defender"].append(totals["defender"] / c.n_defenders)
        team_return["attacker"].append(totals["attacker"] / c.n_attackers)
    env.close()
    return {
        "preset": preset,
        "crash_mode": crash_mode,
        "episodes": episodes,
        "seed": seed,
        "outcomes": {k: outcomes.get(k, 0) for k in OUTCOMES[1:]},
        "mean_length": float(np.mean(lengths)),
        "mean_crashes": float(np.mean(crashes)),
        "mean_defender_return": float(np.mean(team_return["defender"])),
        "mean_attacker_return": float(np.mean(team_return["attacker"])),
    }


def format_table(summary: dict[str, Any]) -> str:
    n = summary["episodes"]
    lines = [
        f"ODG {summary['preset']} ({summary['crash_mode']}), random actions, {n} episodes, seed {summary['seed']}",
        f"{'outcome':<16}{'episodes':>10}{'share':>9}",
    ]
    for k, v in summary["outcomes"].items():
        lines.append(f"{k:<16}{v:>10}{v / n:>9.1%}")
    lines += [
        f"{'mean length':<16}{summary['mean_length']:>10.2f}",
        f"{'mean crashes':<16}{summary['mean_crashes']:>10.2f}",
        f"{'defender return':<16}{summary['mean_defender_return']:>10.2f}  (per agent, per episode)",
        f"{'attacker return':<16}{summary['mean_attacker_return']:>10.2f}  (per agent, per episode)",
    ]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="odg-env", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command")
    p = sub.add_parser("play", help="run episodes and print an outcome table (default)")
    p.add_argument("--preset", default="3v3", choices=sorted(PRESETS))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--crash-mode", default="freeze", choices=["freeze", "continue"])
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of a table")
    g = sub.add_parser("gif", help="save one episode as an animated GIF")
    g.add_argument("--out", default="episode.gif", help="path of the GIF (default: episode.gif)")
    g.add_argument("--preset", default="3v3", choices=sorted(PRESETS))
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--crash-mode", default="freeze", choices=["freeze", "continue"])
    g.add_argument(
        "--max-cycles", type=int, default=None, help="episode length limit (default: the config's)"
    )
    g.add_argument("--defender", default="scripted", choices=["scripted", "random", "zero"])
    g.add_argument("--attacker", default="scripted", choices=["scripted", "random", "zero"])
    g.add_argument("--fps", type=float, default=10.0)
    g.add_argument("--size", type=int, default=480, help="frame width and height in pixels")
    policy_help = "an anchor (random, zero, scripted) or module:attr (a policy, or a factory(config, team))"
    e = sub.add_parser("evaluate", help="evaluate a defender policy against an attacker policy")
    e.add_argument("--defenders", default="scripted", help=policy_help)
    e.add_argument("--attackers", default="scripted", help=policy_help)
    _game_args(e)
    e.add_argument("--num-worlds", type=int, default=256, help="episodes played at once")
    l_ = sub.add_parser("leaderboard", help="rank team policies against the anchor opponents")
    l_.add_argument("--team", default="defender", choices=["defender", "attacker"])
    l_.add_argument(
        "--submit",
        action="append",
        default=[],
        metavar="NAME=SPEC",
        help=f"a policy to rank (repeatable); SPEC is {policy_help}",
    )
    _game_args(l_)
    return parser


def _game_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="3v3", choices=sorted(PRESETS))
    p.add_argument("--crash-mode", default="freeze", choices=["freeze", "continue"])
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="also write the result as JSON to this path (atomically)")


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or (argv[0].startswith("-") and argv[0] not in ("-h", "--help")):
        argv = ["play", *argv]
    args = build_parser().parse_args(argv)
    if args.command == "play":
        if args.episodes < 1:
            print(f"odg-env: error: --episodes must be >= 1, got {args.episodes}", file=sys.stderr)
            return 2
        summary = play(args.preset, args.episodes, args.seed, args.crash_mode)
        print(json.dumps(summary, indent=2) if args.json else format_table(summary))
    elif args.command == "gif":
        return gif(args)
    elif args.command in ("evaluate", "leaderboard"):
        try:
            return evaluate_command(args)
        except (ValueError, TypeError) as err:
            print(f"odg-env: error: {err}", file=sys.stderr)
            return 2
    return 0


def evaluate_command(args: argparse.Namespace) -> int:
    """The ``evaluate`` and ``leaderboard`` subcommands."""
    from odg_env.eval.leaderboard import format_leaderboard, leaderboard
    from odg_env.eval.runner import evaluate
    from odg_env.io import write_json_atomic

    # Like ``python -m``: "module:attr" policies are importable from the current directory.
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())

    game = {"preset": args.preset, "crash_mode": args.crash_mode}
    record: dict[str, Any]
    if args.command == "evaluate":
        res = evaluate(
            args.defenders,
            args.attackers,
            episodes=args.episodes,
            num_worlds=args.num_worlds,
            seed=args.seed,
            **game,
        )
        print(res.table())
        record = res.to_dict(per_episode=True)
    else:
        submissions = {}
        for item in args.submit:
            name, sep, spec = item.partition("=")
            if not sep or not name or not spec:
                raise ValueError(f"--submit takes NAME=SPEC, got {item!r}")
            submissions[name] = spec
        record = leaderboard(args.team, submissions, episodes=args.episodes, seed=args.seed, **game)
        print(format_leaderboard(record))
    if args.out:
        print(f"wrote {write_json_atomic(args.out, record)}")
    return 0


def gif(args: argparse.Namespace) -> int:
    """The ``gif`` subcommand: save one episode and print where it went."""
    from odg_env.render.gif import save_episode_gif

    extra: dict[str, Any] = {"crash_mode": args.crash_mode}
    if args.max_cycles is not None:
        extra["max_cycles"] = args.max_cycles
    try:
        path = save_episode_gif(
            args.out,
            preset=args.preset,
            seed=args.seed,
            defender_policy=args.defender,
            attacker_policy=args.attacker,
            fps=args.fps,
            size=args.size,
            **extra,
        )
    except (ValueError, TypeError) as err:
        print(f"odg-env: error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
