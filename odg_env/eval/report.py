"""The league's outputs: the summary record, JSON in the marl-eval layout, Markdown, HTML and text.

:func:`summarize_league` turns a :class:`~odg_env.eval.league.CrossPlay` into one JSON-friendly record;
the writers render it. The scores, defined once here (and in ``odg-env league --help`` and the README):

- **win rate** (per team, per scenario and overall): the team's own outcome rate
  (:mod:`odg_env.eval.metrics`) pooled over every episode against every opponent run of the population,
  with a 95% Wilson interval (:func:`odg_env.eval.stats.wilson_interval`);
- **payoff** of a match: the defenders' score, ``defenders_win_rate + timeout_rate / 2`` (a timeout
  counts half a win for each side; the attackers' score is ``1 - payoff``), pooled over the scenarios
  and runs of two entries to give the cross-play matrix (defender entries x attacker entries);
- **Nash score**: an entry's payoff against the maximum-entropy Nash mixture of the other team
  (Nash averaging, :func:`odg_env.eval.ratings.nash_averaging`): beating weak anchors adds nothing,
  since the Nash mixture gives them no weight; the ranking is by it;
- **rating**: Elo-scaled Bradley-Terry ratings fitted to the episode wins of the matrix (a timeout counts
  half a win for each side), with Laplace (normal approximation of the posterior) 95% intervals, which
  keep their coverage at the edges where the bootstrap's undercover
  (:func:`odg_env.eval.ratings.bradley_terry`);
- **paired**: neighbours in the ranking are compared episode by episode on the worlds both played
  against the same opponents (:func:`odg_env.eval.stats.paired_difference`);
- an entry of several runs (training seeds) also gets the IQM of its runs' win rates (each over the
  worlds the run played: the runs share a match's episodes, run ``e mod S`` playing episode ``e``) with a
  stratified bootstrap interval over the tasks (scenario, opponent entry)
  (:func:`odg_env.eval.stats.aggregate_seeds`).

Ranks follow :func:`odg_env.eval.stats.rank_with_ties` on the Nash scores (rounded to 1e-6): equal
scores share a rank, shown as ``=k``, and tied entries are listed by name, never by insertion order.
"""

from __future__ import annotations

import html
import itertools
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odg_env.eval import stats
from odg_env.eval.benchmark import ENV_ID, MatchResult
from odg_env.eval.league import CrossPlay, Entry
from odg_env.eval.metrics import METRICS
from odg_env.eval.policy import Team
from odg_env.eval.ratings import bradley_terry, nash_averaging
from odg_env.sim.state import ATTACKERS_WIN, DEFENDERS_WIN, TIMEOUT

TEAMS: tuple[Team, ...] = ("defender", "attacker")

#: One-line definitions of every score of the report (shown by the CLI and the pages).
SCORES: dict[str, str] = {
    "win_rate": "the team's own outcome rate, pooled over all episodes against all opponents (Wilson 95%)",
    "payoff": "the defenders' score of a match: defenders_win_rate + timeout_rate / 2 (attackers': 1 - it)",
    "nash": "the entry's score against the maximum-entropy Nash mixture of the other team (Nash averaging)",
    "rating": "Elo-scaled Bradley-Terry rating of the episode wins (timeouts half), Laplace 95% interval",
    "iqm": "interquartile mean of the runs' win rates over training seeds (stratified bootstrap 95%)",
    "paired": "mean paired difference of two entries' win indicators on the same worlds (t 95%, McNemar)",
}


def _counts(r: MatchResult) -> tuple[int, int, int]:
    o = r.outcome
    return int((o == DEFENDERS_WIN).sum()), int((o == ATTACKERS_WIN).sum()), int((o == TIMEOUT).sum())


def _wilson(k: int, n: int) -> list[float] | None:
    if n == 0:
        return None
    lo, hi = stats.wilson_interval(k, n)
    return [float(lo), float(hi)]


def summarize_league(cp: CrossPlay, *, rating_reps: int = 1000, seed: int = 0) -> dict[str, Any]:
    """The league's record: rankings per team, the cross-play matrix and per-scenario win rates.

    Args:
        cp: The cross-play results.
        rating_reps: Bootstrap resamples of the seed aggregates' intervals.
        seed: Seed of those resamplings.
    """
    scen = [s.name for s in cp.definition.scenarios]
    defenders, attackers = cp.defenders(), cp.attackers()
    d_index = {e.name: k for k, e in enumerate(defenders)}
    a_index = {e.name: k for k, e in enumerate(attackers)}
    nd, na = len(defenders), len(attackers)
    # counts[s, i, j] = (defenders_win, attackers_win, timeout, episodes) of the match of i and j
    counts = np.zeros((len(scen), nd, na, 4), dtype=np.int64)
    # per (team, entry, run): {(scenario, opponent): the run's win rate on the match's worlds it played}
    run_rates: dict[tuple[str, str, int], dict[tuple[str, str], float]] = {}
    for si, s in enumerate(scen):
        for (dn, an), r in cp.results.get(s, {}).items():
            if dn not in d_index or an not in a_index:
                continue
            dw, aw, to = _counts(r)
            n = r.outcome.size
            counts[si, d_index[dn], a_index[an]] += (dw, aw, to, n)
            sides: tuple[tuple[Team, str, str, int], ...] = (
                ("defender", dn, an, DEFENDERS_WIN),
                ("attacker", an, dn, ATTACKERS_WIN),
            )
            for team, name, opp, code in sides:
                for run in range(cp.runs(name, team)):
                    played = r.outcome[cp.run_mask(name, team, run, n)]
                    if played.size:
                        run_rates.setdefault((team, name, run), {})[s, opp] = float((played == code).mean())
    tot = counts.sum(axis=0)  # (nd, na, 4)
    d_score = tot[..., 0] + 0.5 * tot[..., 2]  # the defenders' wins, a timeout counting half
    with np.errstate(invalid="ignore", divide="ignore"):
        payoff = d_score / tot[..., 3]
        per_scenario = (counts[..., 0] + 0.5 * counts[..., 2]) / counts[..., 3]
    d_names, a_names = [e.name for e in defenders], [e.name for e in attackers]
    record: dict[str, Any] = {
        "league": cp.definition.to_dict(),
        "league_hash": cp.definition.hash,
        "generated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "scenarios": scen,
        "scores": SCORES,
        "metrics": METRICS,
        "missing_matches": cp.missing(),
        "matrix": {
            "defenders": d_names,
            "attackers": a_names,
            "payoff": _json_matrix(payoff),
            "per_scenario": {s: _json_matrix(per_scenario[si]) for si, s in enumerate(scen)},
        },
        "teams": {},
    }
    complete = nd > 0 and na > 0 and bool((tot[..., 3] > 0).all())
    nash = ratings = None
    if complete:
        ne = nash_averaging(payoff, row_names=d_names, col_names=a_names)
        nash = (ne.row_payoff, ne.col_payoff)
        record["nash"] = {
            "value": ne.value,
            "defender_mixture": ne.row_mixture,
            "attacker_mixture": ne.col_mixture,
        }
        bt = bradley_terry(d_score, tot[..., 3], row_names=d_names, col_names=a_names, interval="laplace")
        ratings = (bt.rows, bt.cols)
    for t, team in enumerate(TEAMS):
        ents = defenders if team == "defender" else attackers
        wins_col = 0 if team == "defender" else 1
        rows = []
        for k, e in enumerate(ents):
            per = (counts[:, k, :, :] if team == "defender" else counts[:, :, k, :]).sum(axis=1)  # (S, 4)
            per_s = {}
            for si, s in enumerate(scen):
                n, w = int(per[si, 3]), int(per[si, wins_col])
                per_s[s] = {"win_rate": w / n if n else None, "ci": _wilson(w, n), "episodes": n}
            n_all, w_all = int(per[:, 3].sum()), int(per[:, wins_col].sum())
            rating = None if ratings is None else ratings[t].get(e.name)
            row: dict[str, Any] = {
                "name": e.name,
                "kind": e.kind,
                "runs": len(e.specs(team)),
                "win_rate": w_all / n_all if n_all else None,
                "win_rate_ci": _wilson(w_all, n_all),
                "episodes": n_all,
                "scenarios": per_s,
                "nash": None if nash is None else _num(nash[t][e.name]),
                "rating": None if rating is None else _num(rating.rating),
                "rating_ci": None if rating is None else [_num(rating.low), _num(rating.high)],
                "iqm": None,
            }
            runs = [run_rates.get((team, e.name, r), {}) for r in range(len(e.specs(team)))]
            tasks = sorted(set.intersection(*(set(x) for x in runs))) if runs else []
            if len(runs) > 1 and tasks:
                agg = stats.aggregate_seeds(
                    np.array([[x[task] for task in tasks] for x in runs]), reps=rating_reps, seed=seed
                )["iqm"]
                row["iqm"] = {"estimate": agg.estimate, "low": agg.low, "high": agg.high}
            rows.append(row)
        _rank(rows)
        record["teams"][team] = rows
        record.setdefault("paired", {})[team] = _paired(cp, team, [r["name"] for r in rows])
    return record


def _wins(cp: CrossPlay, team: str, name: str) -> dict[tuple[str, str], NDArray[np.float64]]:
    """Entry ``name``'s per-episode wins (0/1) in every match, by (scenario, opponent), in episode order."""
    code = DEFENDERS_WIN if team == "defender" else ATTACKERS_WIN
    out = {}
    for s, res in cp.results.items():
        for (dn, an), r in res.items():
            if team == "defender" and dn == name:
                out[s, an] = (r.outcome == code).astype(np.float64)
            elif team == "attacker" and an == name:
                out[s, dn] = (r.outcome == code).astype(np.float64)
    return out


def _paired(cp: CrossPlay, team: str, ranked: list[str]) -> list[dict[str, Any]]:
    """Paired differences of the win indicators of neighbours in the ranking, on the same worlds.

    Entry ``k`` and ``k + 1`` are compared episode by episode on every world both played against the
    same opponent entry (the same opponent run on each world, see :mod:`odg_env.eval.league`) (:func:`odg_env.eval.stats.paired_difference`: mean difference,
    t interval, exact McNemar p-value).
    """
    out = []
    for a, b in itertools.pairwise(ranked):
        wa, wb = _wins(cp, team, a), _wins(cp, team, b)
        shared = sorted(set(wa) & set(wb))
        if not shared:
            continue
        xa = np.concatenate([wa[k] for k in shared])
        xb = np.concatenate([wb[k] for k in shared])
        if xa.size < 2:
            continue
        d = stats.paired_difference(xa, xb)
        out.append(
            {
                "a": a,
                "b": b,
                "mean": d.mean,
                "ci": [d.low, d.high],
                "mcnemar_p": d.mcnemar_p_value,
                "episodes": d.n,
            }
        )
    return out


def _num(x: Any) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


def _json_matrix(m: NDArray[Any]) -> list[list[float | None]]:
    return [[_num(x) for x in row] for row in np.asarray(m, dtype=np.float64)]


def _rank(rows: list[dict[str, Any]]) -> None:
    """Rank rows by the Nash score (the win rate while the matrix is incomplete), ties as ties."""
    if not rows:
        return
    key = "nash" if all(r["nash"] is not None for r in rows) else "win_rate"
    scores = [round(r[key], 6) if r[key] is not None else -1.0 for r in rows]
    ranked = stats.rank_with_ties(scores, names=[r["name"] for r in rows])
    by_name = {r["name"]: r for r in rows}
    order = []
    for e in ranked:
        r = by_name[e.name]
        r["rank"], r["tied"], r["rank_by"] = e.rank, e.tied, key
        order.append(r)
    rows[:] = order


# ---------------------------------------------------------------------- marl-eval JSON
def to_marl_eval(cp: CrossPlay) -> dict[str, Any]:
    """``{env: {task: {algo: {run: {step: {metric: [...]}}}}}}``, the layout marl-eval reads.

    ``task`` is the scenario, ``algo`` ``<entry>/<team>``, ``run`` ``run_<k>`` (a training seed),
    ``step`` ``absolute_metrics``; each metric is the list of the run's per-match values against every
    opponent entry (its win rate, the team's return and the episode length over the worlds the run
    played), in a fixed opponent order.
    """
    out: dict[str, Any] = {ENV_ID: {}}
    for s in cp.definition.scenarios:
        task: dict[str, Any] = {}
        res = cp.results.get(s.name, {})
        for (dn, an), r in sorted(res.items()):
            n = r.outcome.size
            pairs: tuple[tuple[Team, str], ...] = (("defender", dn), ("attacker", an))
            for team, name in pairs:
                for run in range(cp.runs(name, team)):
                    sel = cp.run_mask(name, team, run, n)
                    if not sel.any():
                        continue
                    part = MatchResult(
                        r.outcome[sel], r.length[sel], r.defender_return[sel], r.attacker_return[sel], 0
                    )
                    m = part.summary(s.config())
                    cell = task.setdefault(f"{name}/{team}", {}).setdefault(f"run_{run}", {})
                    step = cell.setdefault("absolute_metrics", {"win_rate": [], "return": [], "length": []})
                    step["win_rate"].append(m[f"{team}s_win_rate"])
                    step["return"].append(m[f"{team}_return"])
                    step["length"].append(m["length"])
        out[ENV_ID][s.name] = task
    return out


# ---------------------------------------------------------------------- text, Markdown
def _fmt_rate(v: float | None, ci: Sequence[float] | None) -> str:
    if v is None:
        return "-"
    return f"{v:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else f"{v:.3f}"


def _rank_text(r: dict[str, Any]) -> str:
    return f"={r['rank']}" if r["tied"] else str(r["rank"])


def to_markdown(record: dict[str, Any]) -> str:
    """The rankings (one table per team, per-scenario columns) and the cross-play matrix as Markdown."""
    scen = record["scenarios"]
    lines = [
        f"# {record['league']['name']} ({record['league']['episodes']} episodes per match, "
        f"league seed {record['league']['seed']})",
        "",
    ]
    for team in TEAMS:
        rows = record["teams"][team]
        by = rows[0]["rank_by"] if rows else "nash"
        lines += [
            f"## {team.capitalize()}s (ranked by {by})",
            "",
            "| rank | entry | kind | runs | nash | rating | win rate [95%] | " + " | ".join(scen) + " |",
            "|---|---|---|---|---|---|---|" + "---|" * len(scen),
        ]
        for r in rows:
            rating = (
                "-"
                if r["rating"] is None
                else f"{r['rating']:.0f} [{r['rating_ci'][0]:.0f}, {r['rating_ci'][1]:.0f}]"
            )
            nash = "-" if r["nash"] is None else f"{r['nash']:.3f}"
            cells = " | ".join(_fmt_rate(r["scenarios"][s]["win_rate"], None) for s in scen)
            lines.append(
                f"| {_rank_text(r)} | {r['name']} | {r['kind']} | {r['runs']} | {nash} | {rating} | "
                f"{_fmt_rate(r['win_rate'], r['win_rate_ci'])} | {cells} |"
            )
        lines.append("")
    for team in TEAMS:
        pairs = record.get("paired", {}).get(team, [])
        if pairs:
            lines += [
                f"Paired differences of the {team}s' win rates, neighbours in the ranking, same worlds:",
                "",
                "| a - b | difference [95%] | McNemar p | episodes |",
                "|---|---|---|---|",
            ]
            for d in pairs:
                p = "-" if d["mcnemar_p"] is None else f"{d['mcnemar_p']:.3g}"
                lines.append(
                    f"| {d['a']} - {d['b']} | {d['mean']:+.4f} [{d['ci'][0]:+.4f}, {d['ci'][1]:+.4f}] | {p} | "
                    f"{d['episodes']} |"
                )
            lines.append("")
    m = record["matrix"]
    lines += [
        "## Cross-play payoff (the defenders' score: win rate + half the timeouts, all scenarios)",
        "",
        "| defender \\ attacker | " + " | ".join(m["attackers"]) + " |",
        "|---|" + "---|" * len(m["attackers"]),
    ]
    for name, row in zip(m["defenders"], m["payoff"], strict=True):
        lines.append(f"| {name} | " + " | ".join("-" if v is None else f"{v:.2f}" for v in row) + " |")
    lines += ["", "Scores:", *(f"- **{k}**: {v}" for k, v in record["scores"].items()), ""]
    return "\n".join(lines)


def to_text(record: dict[str, Any]) -> str:
    """The ``odg-env league show`` view: both rankings, compact."""
    lines = [f"{record['league']['name']}: {len(record['scenarios'])} scenarios, "
             f"{record['league']['episodes']} episodes per match, {record['missing_matches']} matches missing"]  # fmt: skip
    for team in TEAMS:
        lines.append(f"{team}s:")
        lines.append(f"  {'rank':<5}{'entry':<24}{'nash':>8}{'rating':>8}  win rate [95%]")
        for r in record["teams"][team]:
            nash = "-" if r["nash"] is None else f"{r['nash']:.3f}"
            rating = "-" if r["rating"] is None else f"{r['rating']:.0f}"
            lines.append(
                f"  {_rank_text(r):<5}{r['name']:<24}{nash:>8}{rating:>8}  {_fmt_rate(r['win_rate'], r['win_rate_ci'])}"
            )
    return "\n".join(lines)


# ---------------------------------------------------------------------- HTML
def _color(v: float | None) -> str:
    if v is None:
        return "#dddddd"
    t = max(0.0, min(1.0, v))  # 0: attackers win everything, 1: defenders do
    r, g, b = int(215 - 170 * t), int(70 + 90 * t), int(60 + 170 * t)
    return f"rgb({r},{g},{b})"


def _heatmap_svg(m: dict[str, Any]) -> str:
    cell, left, top = 44, 130, 110
    defs, atts = m["defenders"], m["attackers"]
    w, h = left + cell * len(atts) + 10, top + cell * len(defs) + 10
    parts = [f'<svg id="heatmap" xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" role="img">']
    for j, a in enumerate(atts):
        x = left + j * cell + cell / 2
        parts.append(
            f'<text class="col-label" x="{x}" y="{top - 6}" transform="rotate(-45 {x} {top - 6})" '
            f'font-size="11">{html.escape(a)}</text>'
        )
    for i, d in enumerate(defs):
        y = top + i * cell
        parts.append(
            f'<text class="row-label" x="{left - 6}" y="{y + cell / 2 + 4}" text-anchor="end" '
            f'font-size="11">{html.escape(d)}</text>'
        )
        for j, a in enumerate(atts):
            v = m["payoff"][i][j]
            label = "-" if v is None else f"{v:.2f}"
            parts.append(
                f'<g class="cell" data-defender="{html.escape(d)}" data-attacker="{html.escape(a)}" '
                f'data-payoff="{label}"><rect x="{left + j * cell}" y="{y}" width="{cell - 2}" '
                f'height="{cell - 2}" fill="{_color(v)}"><title>{html.escape(d)} vs {html.escape(a)}: '
                f'{label}</title></rect><text x="{left + j * cell + cell / 2 - 1}" y="{y + cell / 2 + 4}" '
                f'text-anchor="middle" font-size="10">{label}</text></g>'
            )
    parts.append("</svg>")
    return "".join(parts)


def _ratings_svg(team: str, rows: list[dict[str, Any]]) -> str:
    rated = [r for r in rows if r["rating"] is not None and r["rating_ci"] and None not in r["rating_ci"]]
    if not rated:
        return f'<p class="no-ratings">No ratings for the {team}s.</p>'
    lo = min(r["rating_ci"][0] for r in rated)
    hi = max(r["rating_ci"][1] for r in rated)
    span = hi - lo or 1.0
    left, width, row_h = 150, 420, 22
    h = row_h * len(rated) + 30

    def x(v: float) -> float:
        return left + (v - lo) / span * width

    parts = [
        f'<svg class="ratings" id="ratings-{team}" xmlns="http://www.w3.org/2000/svg" width="{left + width + 60}" height="{h}">'
    ]
    for k, r in enumerate(rated):
        y = 15 + k * row_h
        parts.append(
            f'<g class="rating" data-entry="{html.escape(r["name"])}" data-rating="{r["rating"]:.1f}">'
            f'<text x="{left - 8}" y="{y + 4}" text-anchor="end" font-size="11">{html.escape(r["name"])}</text>'
            f'<line x1="{x(r["rating_ci"][0]):.1f}" x2="{x(r["rating_ci"][1]):.1f}" y1="{y}" y2="{y}" '
            f'stroke="#333" stroke-width="2"/><circle cx="{x(r["rating"]):.1f}" cy="{y}" r="4" fill="#1f77b4"/>'
            f'<text x="{x(r["rating_ci"][1]) + 6:.1f}" y="{y + 4}" font-size="10">{r["rating"]:.0f}</text></g>'
        )
    parts.append("</svg>")
    return "".join(parts)


def to_html(record: dict[str, Any]) -> str:
    """A self-contained static page: rankings with intervals, per-scenario columns, ratings, heatmap."""
    scen = record["scenarios"]
    lg = record["league"]
    body = [
        f"<h1>{html.escape(lg['name'])}</h1>",
        f'<p class="meta">{len(scen)} scenarios, {lg["episodes"]} episodes per match, league seed '
        f"{lg['seed']}, definition {record['league_hash']}, generated {record['generated']}; "
        f"{record['missing_matches']} matches missing.</p>",
    ]
    for team in TEAMS:
        rows = record["teams"][team]
        body.append(f'<h2>{team.capitalize()}s</h2><table class="ranking" id="ranking-{team}"><thead><tr>')
        heads = ["rank", "entry", "kind", "runs", "nash", "rating [95%]", "win rate [95%]", *scen]
        body.append("".join(f"<th>{html.escape(h)}</th>" for h in heads) + "</tr></thead><tbody>")
        for r in rows:
            rating = (
                "-"
                if r["rating"] is None
                else f"{r['rating']:.0f} [{r['rating_ci'][0]:.0f}, {r['rating_ci'][1]:.0f}]"
            )
            nash = "-" if r["nash"] is None else f"{r['nash']:.3f}"
            cells = [
                _rank_text(r),
                r["name"],
                r["kind"],
                str(r["runs"]),
                nash,
                rating,
                _fmt_rate(r["win_rate"], r["win_rate_ci"]),
                *(_fmt_rate(r["scenarios"][s]["win_rate"], r["scenarios"][s]["ci"]) for s in scen),
            ]
            body.append(
                f'<tr class="rank-row" data-entry="{html.escape(r["name"])}" data-rank="{r["rank"]}">'
                + "".join(f"<td>{html.escape(c)}</td>" for c in cells)
                + "</tr>"
            )
        body.append("</tbody></table>")
        body.append(f"<h3>{team.capitalize()} ratings (95% intervals)</h3>" + _ratings_svg(team, rows))
    body.append(
        "<h2>Cross-play payoff</h2><p>The defenders' score (win rate + half the timeouts), all scenarios; rows: defenders, columns: attackers.</p>"
    )
    body.append(_heatmap_svg(record["matrix"]))
    body.append("<h2>Scores</h2><dl>" + "".join(
        f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in record["scores"].items()
    ) + "</dl>")  # fmt: skip
    style = (
        "body{font-family:sans-serif;margin:2em;color:#222}table{border-collapse:collapse;margin:1em 0}"
        "th,td{border:1px solid #bbb;padding:3px 7px;font-size:13px;text-align:right}"
        "td:nth-child(2),td:nth-child(3){text-align:left}th{background:#eee}.meta{color:#555}"
    )
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(lg['name'])} results</title><style>{style}</style></head><body>"
        + "\n".join(body)
        + "</body></html>\n"
    )


def entries_of(record: dict[str, Any]) -> list[str]:
    """Every entry name of a record (both teams)."""
    return sorted({r["name"] for t in TEAMS for r in record["teams"][t]})


__all__ = ["SCORES", "Entry", "summarize_league", "to_html", "to_markdown", "to_marl_eval", "to_text"]
