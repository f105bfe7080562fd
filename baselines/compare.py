"""The table of ``BASELINES.md``: trained teams against the scripted anchors and the FA-MADDPG checkpoints.

For one game preset, every trained attacker policy plays the scripted defenders and every trained
defender policy the scripted attackers, each over ``episodes`` episodes of
:func:`odg_env.eval.runner.evaluate` (the same seed for all, so every row sees the same starts); the
scripted-vs-scripted game on the same episodes is the reference row. With ``--fa-maddpg RUN_DIR`` the
trained teams also play the FA-MADDPG run's opposite team head to head (and the FA-MADDPG teams play
the scripted anchors, for comparison). Each rate is ``[mean, low, high]`` with a 95% bootstrap interval
over episodes; ``wilson`` holds the 95% Wilson intervals of both rates, ``outcomes`` the counts and
``length`` the mean episode length in steps (bootstrap interval; where every game is won by the
attackers, how long the defenders hold them off).
Several policies of one team (one per training seed) are summarised as the mean over seeds with a 95%
bootstrap interval over seeds.

    python -m odg_baselines.compare --preset 3v3 --attackers runs/att_s*/attacker.npz \\
        --defenders runs/def_s*/defender.npz --fa-maddpg results/runs/3v3/fa_maddpg/seed0 --out table.json

``--markdown`` prints the table as the Markdown of ``BASELINES.md`` instead (:func:`markdown_table`; also
from a saved table: ``--from table.json --markdown``).

``--paired`` adds, for every trained team, its paired difference against the scripted team in its place
(:func:`paired_vs_scripted`): both play the same ``episodes`` episodes of the league's match runner
(:func:`odg_env.eval.benchmark.play_match`, one world stream per episode, seed ``seed``) against the
scripted opponent, and :func:`odg_env.eval.stats.paired_difference` compares their win indicators
episode by episode (the Agresti-Min interval and the exact McNemar test). A learned team that differs
from the heuristic on a few episodes only shows a difference that two unpaired intervals would hide.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fa_maddpg.common.evaluation import mean_ci
from odg_env._argparse import OneLineParser, fail, int_range
from odg_env.config import PRESETS, ODGConfig
from odg_env.eval.policy import PolicySpec
from odg_env.eval.runner import evaluate
from odg_env.eval.stats import wilson_interval
from odg_env.io import write_json_atomic


def _rate(
    defenders: PolicySpec, attackers: PolicySpec, env: ODGConfig, episodes: int, seed: int
) -> dict[str, Any]:
    res = evaluate(defenders, attackers, env, episodes=episodes, seed=seed)
    a, d, n = res.attackers_win_rate, res.defenders_win_rate, res.length
    wilson = {
        k: list(wilson_interval(int(res.outcomes[k]), res.episodes))
        for k in ("attackers_win", "defenders_win")
    }
    return {
        "attackers_win": [a.mean, a.low, a.high],
        "defenders_win": [d.mean, d.low, d.high],
        "length": [n.mean, n.low, n.high],
        "wilson": wilson,
        "outcomes": dict(res.outcomes),
    }


def _over_seeds(rows: list[dict[str, Any]], key: str) -> list[float]:
    return list(mean_ci([r[key][0] for r in rows]))


def compare(
    preset: str,
    attackers: Sequence[str] = (),
    defenders: Sequence[str] = (),
    fa_maddpg: str | None = None,
    *,
    episodes: int = 1000,
    seed: int = 20_000,
) -> dict[str, Any]:
    """Evaluate the policies (``.npz`` specs); returns the table as a dict (see the module docstring)."""
    env = ODGConfig.from_kwargs(preset=preset)
    missing = [s for s in (*attackers, *defenders) if s.endswith(".npz") and not Path(s).is_file()]
    if missing:  # before hours of evaluation, not after
        raise ValueError(f"no policy weights at {missing}")
    out: dict[str, Any] = {"preset": preset, "episodes": episodes, "seed": seed}
    out["scripted_vs_scripted"] = _rate("scripted", "scripted", env, episodes, seed)
    fa: dict[str, PolicySpec] = {}
    if fa_maddpg is not None:
        from fa_maddpg.policy import load_policy

        fa = {t: load_policy(fa_maddpg, t) for t in ("defender", "attacker")}
        out["fa_maddpg"] = {
            "run": fa_maddpg,
            "attackers_vs_scripted": _rate("scripted", fa["attacker"], env, episodes, seed),
            "defenders_vs_scripted": _rate(fa["defender"], "scripted", env, episodes, seed),
        }
    for team, specs in (("attacker", attackers), ("defender", defenders)):
        rows = []
        for spec in specs:
            row: dict[str, Any] = {"policy": spec}
            if team == "attacker":
                row["vs_scripted"] = _rate("scripted", spec, env, episodes, seed)
                if fa:
                    row["vs_fa_maddpg"] = _rate(fa["defender"], spec, env, episodes, seed)
            else:
                row["vs_scripted"] = _rate(spec, "scripted", env, episodes, seed)
                if fa:
                    row["vs_fa_maddpg"] = _rate(spec, fa["attacker"], env, episodes, seed)
            rows.append(row)
        if rows:
            win = "attackers_win" if team == "attacker" else "defenders_win"
            summary = {"win_vs_scripted": _over_seeds([r["vs_scripted"] for r in rows], win)}
            if fa:
                summary["win_vs_fa_maddpg"] = _over_seeds([r["vs_fa_maddpg"] for r in rows], win)
            out[f"{team}s"] = {"runs": rows, "mean_over_seeds": summary}
    return out


def paired_vs_scripted(
    preset: str, team: str, specs: Sequence[str], *, episodes: int = 10_000, seed: int = 20_000
) -> list[dict[str, Any]]:
    """Each trained ``team`` of ``specs`` against the scripted team in its place, on the same episodes.

    Returns one record per spec: ``learned`` and ``scripted`` (the two win rates of ``team`` against the
    scripted opponent), ``difference`` ``[mean, low, high]`` (95% Agresti-Min interval of the paired
    difference of the win indicators), ``mcnemar_p`` and ``episodes``.
    """
    from odg_env.eval.benchmark import LeagueDefinition, Scenario, play_match
    from odg_env.eval.policy import resolve_policy
    from odg_env.eval.stats import paired_difference
    from odg_env.sim.state import ATTACKERS_WIN, DEFENDERS_WIN

    if team not in ("attacker", "defender"):
        raise ValueError(f"team must be 'attacker' or 'defender', got {team!r}")
    scenario = Scenario(preset, "freeze")
    definition = LeagueDefinition(
        name="odg-baselines-paired", presets=(preset,), crash_modes=("freeze",), episodes=episodes, seed=seed
    )
    env = scenario.config()
    other = "defender" if team == "attacker" else "attacker"
    opponent = resolve_policy("scripted", env, other)  # type: ignore[arg-type]
    win = ATTACKERS_WIN if team == "attacker" else DEFENDERS_WIN

    def wins(policy: Any) -> Any:
        defenders, attackers = (opponent, policy) if team == "attacker" else (policy, opponent)
        return play_match(defenders, attackers, definition, scenario).outcome == win

    base = wins(resolve_policy("scripted", env, team))  # type: ignore[arg-type]
    out = []
    for spec in specs:
        mine = wins(resolve_policy(spec, env, team, who=f"{team}s {spec}"))  # type: ignore[arg-type]
        d = paired_difference(mine.astype(float), base.astype(float))
        out.append({"policy": spec, "episodes": int(base.size), "learned": float(mine.mean()),
                    "scripted": float(base.mean()), "difference": [d.mean, d.low, d.high],
                    "mcnemar_p": d.mcnemar_p_value})  # fmt: skip
    return out


def _pct(rate: dict[str, Any], key: str) -> str:
    """``"m% [lo, hi]"`` of one rate of :func:`_rate`, the interval Wilson's (95%, over episodes)."""
    n = sum(rate["outcomes"].values())
    lo, hi = rate["wilson"][key]
    return f"{100 * rate['outcomes'][key] / n:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"


def _label(spec: str) -> str:
    return Path(spec).stem if spec.endswith(".npz") else spec


def markdown_table(table: dict[str, Any]) -> str:
    """The table of :func:`compare` as Markdown rows ``| attackers | defenders | attackers win | defenders
    win | episode length |``: 95% Wilson intervals over episodes per row (the mean length with its
    bootstrap interval), and a row per team with the mean over seeds and its 95% bootstrap interval over
    seeds (the learned team's win rate) where there are several seeds."""
    lengths = "length" in table["scripted_vs_scripted"]  # (tables written before it lack the column)
    lines = [
        "| attackers | defenders | attackers win | defenders win |"
        + (" episode length |" if lengths else ""),
        "|---|---|---|---|" + ("---|" if lengths else ""),
    ]

    def row(att: str, dfn: str, rate: dict[str, Any]) -> None:
        cells = [att, dfn, _pct(rate, "attackers_win"), _pct(rate, "defenders_win")]
        if lengths:
            m, lo, hi = rate["length"]
            cells.append(f"{m:.1f} [{lo:.1f}, {hi:.1f}]")
        lines.append("| " + " | ".join(cells) + " |")

    def seeds_row(att: str, dfn: str, key: str, ci: list[float]) -> None:
        if math.isnan(ci[1]):  # one seed: no interval over seeds, no row
            return
        cell = f"**{100 * ci[0]:.1f}% [{100 * ci[1]:.1f}, {100 * ci[2]:.1f}]** (over seeds)"
        lines.append(f"| {att} | {dfn} | {cell if key == 'attackers_win' else ''} | "
                     f"{cell if key == 'defenders_win' else ''} |" + (" |" if lengths else ""))  # fmt: skip

    row("scripted", "scripted", table["scripted_vs_scripted"])
    fa = table.get("fa_maddpg")
    att, dfn = table.get("attackers"), table.get("defenders")
    n_att, n_dfn = (len(t["runs"]) if t else 0 for t in (att, dfn))
    if att:
        for r in att["runs"]:
            row(_label(r["policy"]), "scripted", r["vs_scripted"])
        seeds_row(f"{n_att} seeds", "scripted", "attackers_win", att["mean_over_seeds"]["win_vs_scripted"])
    if dfn:
        for r in dfn["runs"]:
            row("scripted", _label(r["policy"]), r["vs_scripted"])
        seeds_row("scripted", f"{n_dfn} seeds", "defenders_win", dfn["mean_over_seeds"]["win_vs_scripted"])
    if fa:
        row("FA-MADDPG", "scripted", fa["attackers_vs_scripted"])
        row("scripted", "FA-MADDPG", fa["defenders_vs_scripted"])
        if att:
            for r in att["runs"]:
                row(_label(r["policy"]), "FA-MADDPG", r["vs_fa_maddpg"])
            seeds_row(
                f"{n_att} seeds", "FA-MADDPG", "attackers_win", att["mean_over_seeds"]["win_vs_fa_maddpg"]
            )
        if dfn:
            for r in dfn["runs"]:
                row("FA-MADDPG", _label(r["policy"]), r["vs_fa_maddpg"])
            seeds_row(
                "FA-MADDPG", f"{n_dfn} seeds", "defenders_win", dfn["mean_over_seeds"]["win_vs_fa_maddpg"]
            )
    paired = table.get("paired_vs_scripted")
    if paired:
        lines += [
            "",
            f"Paired against the scripted team in its place ({paired['episodes']:,} episodes of the match "
            f"runner, seed {paired['seed']}; 95% Agresti-Min interval, exact McNemar p):",
            "",
            "| team | policy | its win rate | scripted team's | paired difference (points) | McNemar p |",
            "|---|---|---|---|---|---|",
        ]
        for team in ("attacker", "defender"):
            for r in paired.get(f"{team}s", []):
                m, lo, hi = (100 * x for x in r["difference"])
                p_value = r["mcnemar_p"]
                lines.append(
                    f"| {team}s | {_label(r['policy'])} | {100 * r['learned']:.2f}% | "
                    f"{100 * r['scripted']:.2f}% | {m:+.2f} [{lo:+.2f}, {hi:+.2f}] | "
                    f"{'n/a' if p_value is None else f'{p_value:.2g}'} |"
                )
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = OneLineParser(
        prog="python -m odg_baselines.compare",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--preset", default="3v3", choices=sorted(PRESETS))
    p.add_argument("--attackers", nargs="*", default=[], help="trained attacker .npz files (one per seed)")
    p.add_argument("--defenders", nargs="*", default=[], help="trained defender .npz files (one per seed)")
    p.add_argument("--fa-maddpg", default=None, help="an FA-MADDPG run directory (checkpoint or policy.npz)")
    p.add_argument("--episodes", type=int_range(1), default=1000)
    p.add_argument("--seed", type=int_range(0), default=20_000)
    p.add_argument("--out", default=None, help="write the table as JSON here")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown, not JSON")
    p.add_argument("--from", dest="source", default=None, help="render this saved table, evaluate nothing")
    p.add_argument("--paired", action="store_true",
                   help="add each trained team's paired difference against the scripted team in its place")  # fmt: skip
    p.add_argument(
        "--paired-episodes", type=int_range(2), default=10_000, help="episodes of the paired matches"
    )
    args = p.parse_args(argv)
    try:
        if args.source is not None:
            table = json.loads(Path(args.source).read_text())
            if not isinstance(table, dict) or "scripted_vs_scripted" not in table:
                raise ValueError(f"{args.source} is not a table of odg_baselines.compare")
            print(markdown_table(table) if args.markdown else json.dumps(table, indent=2), end="")
            return 0
        table = compare(
            args.preset,
            args.attackers,
            args.defenders,
            args.fa_maddpg,
            episodes=args.episodes,
            seed=args.seed,
        )
        if args.paired:
            table["paired_vs_scripted"] = {
                "episodes": args.paired_episodes,
                "seed": args.seed,
                **{
                    f"{team}s": paired_vs_scripted(
                        args.preset, team, specs, episodes=args.paired_episodes, seed=args.seed
                    )
                    for team, specs in (("attacker", args.attackers), ("defender", args.defenders))
                    if specs
                },
            }
        if args.out:
            write_json_atomic(args.out, table, sort_keys=True)
    except (ValueError, TypeError, OSError) as err:
        fail("compare", str(err))
    print(markdown_table(table) if args.markdown else json.dumps(table, indent=2), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
