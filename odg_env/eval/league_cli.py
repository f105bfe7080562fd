"""``odg-env league submit|run|show|export``: the league on the command line.

- ``submit NAME --defender SPEC --attacker SPEC``: probe a submission on every scenario and record it in
  the store (a flag repeated gives one run per training seed);
- ``run``: play every match the store lacks between the anchors, the shipped opponents and every
  submission (those of ``submit`` and those given to ``run`` itself), then optionally export;
- ``show``: the rankings as text;
- ``export --out DIR``: ``league.json`` (our record), ``marl_eval.json`` (marl-eval layout),
  ``league.md`` and ``league.html``.

One command runs the whole league on the examples::

    odg-env league run --path examples --defender guard=league_submission_defender:policy \\
        --attacker dodger=league_submission_attacker:policy --out league-results
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from odg_env._argparse import existing_dir, int_range

SCORE_HELP = (
    "Scores: win rate = the team's own outcome rate (defenders: every attacker intercepted; attackers: "
    "the target hit; a timeout is neither) pooled over all episodes against all opponents, with a 95% "
    "Wilson interval; payoff = a match's defenders' win rate + half its timeouts (the attackers': "
    "1 - it); nash = the entry's payoff against the maximum-entropy Nash mixture of the other team (the "
    "ranking; weak opponents get no weight); rating = Elo-scaled Bradley-Terry rating of the episode wins "
    "(timeouts half), Laplace 95% interval; iqm = interquartile mean of the win rates of an entry's "
    "training seeds (runs), stratified-bootstrap 95% interval; paired = mean difference of two "
    "neighbours' win indicators on the same worlds (t 95% interval, McNemar p-value). The runs of an "
    "entry share each match's episodes (run e mod S plays episode e). Tied ranks are shown as =k."
)


def add_league_parser(sub: Any) -> None:
    """Add the ``league`` subcommand and its own subcommands to ``sub``."""
    from odg_env.eval.benchmark import LeagueDefinition
    from odg_env.eval.jobs import BACKENDS
    from odg_env.eval.store import DEFAULT_STORE

    default = LeagueDefinition()
    fmt = argparse.ArgumentDefaultsHelpFormatter
    lg = sub.add_parser(
        "league",
        help="the cross-play league (odg-league-v0): submit, run, show, export",
        description=f"The ODG league {default.name}: every defender against every attacker on "
        f"{len(default.scenarios)} scenarios (presets {', '.join(default.presets)} x crash modes "
        f"{', '.join(default.crash_modes)}), {default.episodes} episodes per match. {SCORE_HELP}",
        formatter_class=fmt,
    )
    cmds = lg.add_subparsers(dest="league_command", required=True)

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--store", default=DEFAULT_STORE, help="the SQLite results store")
        p.add_argument(
            "--definition",
            default=None,
            metavar="FILE.json",
            help="a benchmark definition as JSON (None: odg-league-v0)",
        )
        p.add_argument(
            "--episodes",
            type=int_range(1),
            default=None,
            help="override the definition's episodes per match (None: 1000)",
        )
        p.add_argument(
            "--scenarios",
            default=None,
            metavar="S,S",
            help="override the scenarios, e.g. 3v3-freeze,4v3-continue",
        )
        p.add_argument(
            "--no-opponents", action="store_true", help="leave out the shipped reference opponents"
        )

    def submission_args(p: argparse.ArgumentParser, named: bool) -> None:
        meta = "SPEC" if named else "NAME=SPEC"
        spec_help = (
            "module:attr, an fa_maddpg run folder, FILE.npz weights, opponent:ALGO, or an SB3 FILE.zip "
            "(with --trust-pickle); {preset} in a spec is replaced per scenario; repeat for several seeds"
        )
        p.add_argument(
            "--defender", action="append", default=[], metavar=meta, help=f"a defender policy: {spec_help}"
        )
        p.add_argument(
            "--attacker", action="append", default=[], metavar=meta, help=f"an attacker policy: {spec_help}"
        )
        p.add_argument(
            "--path",
            action="append",
            default=[],
            type=existing_dir,
            metavar="DIR",
            help="also import module:attr policies from this folder (repeatable)",
        )
        p.add_argument(
            "--trust-pickle",
            action="store_true",
            help="allow SB3 .zip policies (unpickled: only trusted files)",
        )

    s = cmds.add_parser("submit", help="probe a submission and record it in the store", formatter_class=fmt)
    s.add_argument("name", help="a unique name (not an anchor's or a shipped opponent's)")
    submission_args(s, True)
    common(s)
    r = cmds.add_parser(
        "run", help="play every match the store lacks", description=SCORE_HELP, formatter_class=fmt
    )
    submission_args(r, False)
    common(r)
    r.add_argument("--backend", default="process", choices=BACKENDS, help="the job runner")
    r.add_argument("--workers", type=int_range(1), default=2, help="worker processes (process backend)")
    r.add_argument(
        "--ray-address", default=None, help="ray.init(address=...) of the ray backend (default: local)"
    )
    r.add_argument("--out", default=None, metavar="DIR", help="then export the outputs to this folder")
    sh = cmds.add_parser("show", help="print the rankings", description=SCORE_HELP, formatter_class=fmt)
    common(sh)
    ex = cmds.add_parser("export", help="write JSON, marl-eval JSON, Markdown and HTML", formatter_class=fmt)
    common(ex)
    ex.add_argument("--out", default="league-results", metavar="DIR", help="the output folder")


def _definition(args: argparse.Namespace) -> Any:
    import dataclasses

    from odg_env.eval.benchmark import LeagueDefinition, Scenario

    d = LeagueDefinition()
    if args.definition:
        d = LeagueDefinition.from_json(Path(args.definition).read_text(encoding="utf-8"))
    if args.episodes is not None:
        d = dataclasses.replace(d, episodes=args.episodes)
    if args.scenarios:
        scen = [Scenario.parse(x.strip()) for x in args.scenarios.split(",") if x.strip()]
        presets = tuple(dict.fromkeys(s.preset for s in scen))
        modes = tuple(dict.fromkeys(s.crash_mode for s in scen))
        if len(presets) * len(modes) != len(scen):
            raise ValueError(
                f"--scenarios must be every combination of some presets and crash modes, got {args.scenarios!r}"
            )
        d = dataclasses.replace(d, presets=presets, crash_modes=modes)
    return d


def _entries(args: argparse.Namespace, store: Any, definition: Any, extra: list[Any]) -> list[Any]:
    from odg_env.eval.league import Entry, population

    subs = []
    for name, rec in store.entries().items():
        for folder in rec["specs"].get("paths", []):
            if folder not in sys.path:
                sys.path.append(folder)
        if name not in {e.name for e in extra}:
            specs = rec["specs"]
            subs.append(
                Entry(name, "submission", tuple(specs.get("defender", [])), tuple(specs.get("attacker", [])))
            )
    return population([*subs, *extra], opponents=not args.no_opponents, definition=definition)


def league_command(args: argparse.Namespace) -> int:
    """Run one ``odg-env league`` subcommand."""
    from odg_env.eval import report
    from odg_env.eval.league import cross_play, make_submission, run_league
    from odg_env.eval.store import ResultsStore

    paths = [str(Path(folder).resolve()) for folder in getattr(args, "path", [])]
    for folder in reversed(paths):
        sys.path.insert(0, folder)
    definition = _definition(args)
    with ResultsStore(args.store) as store:
        taken = set(store.entries())
        extra = []
        if args.league_command == "submit":
            if not args.defender and not args.attacker:
                raise ValueError("submit needs --defender SPEC and/or --attacker SPEC")
            entry = make_submission(
                args.name,
                args.defender,
                args.attacker,
                definition=definition,
                taken=taken,
                trust_pickle=args.trust_pickle,
            )
            store.add_entry(
                entry.name,
                entry.kind,
                {
                    "defender": [str(x) for x in entry.defender],
                    "attacker": [str(x) for x in entry.attacker],
                    "paths": paths,
                },
            )
            print(
                f"submitted {entry.name}: {len(entry.defender)} defender and {len(entry.attacker)} attacker runs"
            )
            return 0
        if args.league_command == "run":
            specs: dict[str, dict[str, list[str]]] = {}
            for team in ("defender", "attacker"):
                for item in getattr(args, team):
                    name, sep, spec = item.partition("=")
                    if not sep or not name or not spec:
                        raise ValueError(f"--{team} takes NAME=SPEC, got {item!r}")
                    specs.setdefault(name, {"defender": [], "attacker": []})[team].append(spec)
            for name, teams in specs.items():
                entry = make_submission(
                    name,
                    teams["defender"],
                    teams["attacker"],
                    definition=definition,
                    taken=taken - {name},
                    trust_pickle=args.trust_pickle,
                )
                store.add_entry(
                    entry.name,
                    entry.kind,
                    {
                        "defender": [str(x) for x in entry.defender],
                        "attacker": [str(x) for x in entry.attacker],
                        "paths": paths,
                    },
                )
                extra.append(entry)
        entries = _entries(args, store, definition, extra)
        if args.league_command == "run":
            done = run_league(
                entries,
                store,
                definition,
                backend=args.backend,
                workers=args.workers,
                ray_address=args.ray_address,
                trust_pickle=args.trust_pickle,
                progress=lambda line: print(line, flush=True),
            )
            rate = done.env_steps / done.wall_s if done.wall_s > 0 else 0.0
            print(
                f"played {done.played} matches ({done.skipped} already stored) in {done.wall_s:.1f} s, "
                f"{done.env_steps} env-steps, {rate:,.0f} env-steps/s"
            )
        record = report.summarize_league(cross_play(entries, store, definition))
        if args.league_command == "show" or (args.league_command == "run" and not args.out):
            print(report.to_text(record))
        out = getattr(args, "out", None)
        if out:
            for path in export(record, cross_play(entries, store, definition), out):
                print(f"wrote {path}")
    return 0


def export(record: dict[str, Any], cp: Any, out: str) -> list[Path]:
    """Write ``league.json``, ``marl_eval.json``, ``league.md`` and ``league.html`` to ``out``."""
    from odg_env.eval import report
    from odg_env.io import write_json_atomic, write_text_atomic

    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    return [
        write_json_atomic(folder / "league.json", record),
        write_json_atomic(folder / "marl_eval.json", report.to_marl_eval(cp)),
        write_text_atomic(folder / "league.md", report.to_markdown(record)),
        write_text_atomic(folder / "league.html", report.to_html(record)),
    ]
