"""The ``odg-env`` command line.

``odg-env play`` (the default) runs episodes of the game through the PettingZoo Parallel API with
random actions for both teams and prints an outcome table.

``odg-env gif --out episode.gif`` saves one episode as an animated GIF (needs the ``render`` extra).

``odg-env league submit|run|show|export`` is the cross-play league of :mod:`odg_env.eval.league`
(``odg-env league --help`` defines every score).

``odg-env evaluate`` and ``odg-env leaderboard`` play team policies given as specs of
:func:`odg_env.eval.policy.resolve_policy`. Only the module a ``module:attr`` spec names is imported,
from the usual ``sys.path``; the current folder is not searched unless given as ``--path .``. A
``*.npz`` spec is pickle-free weights (:mod:`odg_env.eval.weights`, the preferred format for
submissions); a ``*.zip`` spec, an SB3 model, is unpickled on load and is refused without
``--trust-pickle``.

Every mistake (a bad flag value, an output path that cannot be written, a missing extra) ends in one
line ``odg-env: error: ...`` and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from odg_env._argparse import OneLineParser, check_out_path, existing_dir, fail, float_range, int_range
from odg_env.config import COUNT_RANGES, PRESETS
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
    # Running sums, so that memory does not grow with the number of episodes.
    total_length = total_crashes = 0
    total_return = 0.0
    team_return = {"defender": 0.0, "attacker": 0.0}
    n_def = env.config.n_defenders
    team_of = {a: "defender" if i < n_def else "attacker" for i, a in enumerate(env.possible_agents)}
    for ep in range(episodes):
        env.reset(seed=seed + ep)
        totals = {"defender": 0.0, "attacker": 0.0}
        n_crash = 0
        code = 0
        while env.agents:
            actions = {a: rng.uniform(-1.0, 1.0, 2).astype(np.float32) for a in env.agents}
            _, rewards, _, _, infos = env.step(actions)
            for a, r in rewards.items():
                totals[team_of[a]] += r
                n_crash += infos[a]["crashed"]
                code = infos[a]["outcome"]
        outcomes[OUTCOMES[code]] += 1
        total_length += env.world.step
        total_crashes += n_crash
        c = env.config
        team_return["defender"] += totals["defender"] / c.n_defenders
        team_return["attacker"] += totals["attacker"] / c.n_attackers
        total_return += totals["defender"] + totals["attacker"]
    env.close()
    return {
        "preset": preset,
        "crash_mode": crash_mode,
        "episodes": episodes,
        "seed": seed,
        "outcomes": {k: outcomes.get(k, 0) for k in OUTCOMES[1:]},
        "mean_length": total_length / episodes,
        "mean_crashes": total_crashes / episodes,
        "mean_defender_return": team_return["defender"] / episodes,
        "mean_attacker_return": team_return["attacker"] / episodes,
        "completion_rate": (outcomes["attackers_win"] + outcomes["defenders_win"]) / episodes,
        "average_reward": total_return / (episodes * (env.config.n_defenders + env.config.n_attackers)),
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
        f"{'completion rate':<16}{summary['completion_rate']:>19.1%}  (a hit or a full interception, Fig. 7)",
        f"{'average reward':<16}{summary['average_reward']:>19.2f}  (per agent, per episode, all agents; Table 3)",
        f"{'mean length':<16}{summary['mean_length']:>19.2f}  (steps per episode)",
        f"{'crashed agents':<16}{summary['mean_crashes']:>19.2f}  (per episode)",
        f"{'defender return':<16}{summary['mean_defender_return']:>19.2f}  (per defender, per episode)",
        f"{'attacker return':<16}{summary['mean_attacker_return']:>19.2f}  (per attacker, per episode)",
    ]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="odg-env", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command")
    seed = int_range(0)
    positive = int_range(1)
    p = sub.add_parser("play", help="run episodes and print an outcome table (default)")
    p.add_argument("--preset", default="3v3", choices=sorted(PRESETS))
    p.add_argument("--episodes", type=positive, default=100)
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--crash-mode", default="freeze", choices=["freeze", "continue"])
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of a table")
    g = sub.add_parser("gif", help="save one episode as an animated GIF")
    g.add_argument("--out", default="episode.gif", help="path of the GIF (default: episode.gif)")
    g.add_argument("--preset", default="3v3", choices=sorted(PRESETS))
    g.add_argument("--seed", type=seed, default=0)
    g.add_argument("--crash-mode", default="freeze", choices=["freeze", "continue"])
    g.add_argument(
        "--max-cycles",
        type=int_range(1, COUNT_RANGES["max_cycles"][1]),
        default=None,
        help="episode length limit (default: the config's)",
    )
    g.add_argument("--defender", default="scripted", choices=["scripted", "random", "zero"])
    g.add_argument("--attacker", default="scripted", choices=["scripted", "random", "zero"])
    g.add_argument("--fps", type=float_range(0.0, 100.0, lo_open=True), default=10.0)
    g.add_argument("--size", type=int_range(64, 4096), default=480, help="frame width and height in pixels")
    policy_help = (
        "an anchor (random, zero, scripted), module:attr (a policy, or a factory(config, team)), "
        "pickle-free weights FILE.npz, or an SB3 FILE.zip (with --trust-pickle)"
    )
    e = sub.add_parser("evaluate", help="evaluate a defender policy against an attacker policy")
    e.add_argument("--defenders", default="scripted", help=policy_help)
    e.add_argument("--attackers", default="scripted", help=policy_help)
    _game_args(e)
    e.add_argument("--num-worlds", type=positive, default=256, help="episodes played at once")
    l_ = sub.add_parser(
        "leaderboard", help="rank team policies against the anchor opponents (deprecated: use league)"
    )
    l_.add_argument("--team", default="defender", choices=["defender", "attacker"])
    l_.add_argument(
        "--submit",
        action="append",
        default=[],
        metavar="NAME=SPEC",
        help=f"a policy to rank (repeatable); SPEC is {policy_help}",
    )
    _game_args(l_)
    from odg_env.eval.league_cli import add_league_parser

    add_league_parser(sub)
    return parser


def _game_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="3v3", choices=sorted(PRESETS))
    p.add_argument("--crash-mode", default="freeze", choices=["freeze", "continue"])
    p.add_argument("--episodes", type=int_range(1), default=1000)
    p.add_argument("--seed", type=int_range(0), default=0)
    p.add_argument("--out", default=None, help="also write the result as JSON to this path (atomically)")
    p.add_argument(
        "--path",
        action="append",
        default=[],
        type=existing_dir,
        metavar="DIR",
        help="also import module:attr policies from this folder (repeatable; '--path .' for the current "
        "folder, which is not searched otherwise)",
    )
    p.add_argument(
        "--trust-pickle",
        action="store_true",
        help="allow SB3 .zip policies, which are unpickled and can run arbitrary code: only for files you "
        "trust (prefer pickle-free .npz weights)",
    )


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or (argv[0].startswith("-") and argv[0] not in ("-h", "--help")):
        argv = ["play", *argv]
    args = build_parser().parse_args(argv)
    try:
        if getattr(args, "out", None) is not None:
            check_out_path(args.out)  # before any work
        if args.command == "play":
            summary = play(args.preset, args.episodes, args.seed, args.crash_mode)
            print(json.dumps(summary, indent=2) if args.json else format_table(summary))
        elif args.command == "gif":
            return gif(args)
        elif args.command in ("evaluate", "leaderboard"):
            return evaluate_command(args)
        elif args.command == "league":
            from odg_env.eval.league_cli import league_command

            return league_command(args)
    except (ValueError, TypeError, OSError) as err:
        fail("odg-env", str(err))
    return 0


def evaluate_command(args: argparse.Namespace) -> int:
    """The ``evaluate`` and ``leaderboard`` subcommands."""
    from odg_env.eval.leaderboard import format_leaderboard, leaderboard
    from odg_env.eval.runner import evaluate
    from odg_env.io import write_json_atomic

    # Only the folders the user named are searched for "module:attr" policies, besides sys.path.
    for folder in reversed(args.path):
        sys.path.insert(0, folder)

    game = {"preset": args.preset, "crash_mode": args.crash_mode}
    record: dict[str, Any]
    if args.command == "evaluate":
        res = evaluate(
            args.defenders,
            args.attackers,
            episodes=args.episodes,
            num_worlds=args.num_worlds,
            seed=args.seed,
            trust_pickle=args.trust_pickle,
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
        record = leaderboard(
            args.team,
            submissions,
            episodes=args.episodes,
            seed=args.seed,
            trust_pickle=args.trust_pickle,
            **game,
        )
        print(format_leaderboard(record))
    if args.out:
        print(f"wrote {write_json_atomic(args.out, record)}")
    return 0


def gif(args: argparse.Namespace) -> int:
    """The ``gif`` subcommand: save one episode and print where it went."""
    from gymnasium.error import DependencyNotInstalled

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
    except DependencyNotInstalled as err:
        fail("odg-env", f"odg-env gif: {err}")
    except ImportError as err:
        fail("odg-env", f'odg-env gif needs the render extra (pip install "odg-env[render]"): {err}')
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
